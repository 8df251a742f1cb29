# Three strided convs: tests and quick CPU checks
_target_: mtp.models.backbones.create_backbone
name: tiny_cnn
in_chans: ${raster.channels}
pretrained: false
width: 16
