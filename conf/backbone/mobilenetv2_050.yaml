# MobileNet-v2 at width 0.5 (the CPU preset's backbone)
_target_: mtp.models.backbones.create_backbone
name: mobilenetv2_050
in_chans: ${raster.channels}
pretrained: false
