# MTP with the angle distance (the paper's choice for intersections): loss/mtp with loss/distance=angle
defaults:
  - mtp
  - _self_
