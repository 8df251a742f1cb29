# Any timm model (pip install -e '.[timm]', GPU machines): backbone=timm backbone.name=timm/resnet50
# Further keys reach timm.create_model, e.g. +backbone.drop_rate=0.1
_target_: mtp.models.backbones.create_backbone
name: timm/resnet18
in_chans: ${raster.channels}
pretrained: false
