name: mobilenetv2_100   # the paper's MobileNet-v2, trained from scratch
pretrained: false
