# The paper's MobileNet-v2, trained from scratch. Keys besides _target_ go to the backbone's entry point.
_target_: mtp.models.backbones.create_backbone
name: mobilenetv2_100
in_chans: ${raster.channels}
pretrained: false
