name: mobilenetv2_050
pretrained: false
