name: tiny_cnn          # tests and quick CPU checks
pretrained: false
