# Any timm model (pip install -e '.[timm]', GPU machines): backbone=timm backbone.name=timm/resnet50
name: timm/resnet18
pretrained: false
