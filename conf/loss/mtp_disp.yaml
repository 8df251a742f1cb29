# MTP with the displacement distance: loss/mtp with loss/distance=displacement
defaults:
  - mtp
  - override distance: displacement
  - _self_
