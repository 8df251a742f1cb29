# python src/export.py ckpt_path=<ckpt> format=onnx|torchscript out=<file>
# ONNX needs the export extra: pip install -e '.[export]' (onnx, onnxscript, onnxruntime; no other torch)
defaults:
  - paths: default
  - hydra: default
  - _self_

task_name: export
ckpt_path: ???
mode_temperature: null   # null: the checkpoint's (model.mode_temperature; 1 before it); T > 0 divides the mode logits
format: onnx          # onnx | torchscript
out: ${paths.run_dir}/model.${format}
overwrite: false
# modules besides mtp whose classes a checkpoint may build at its extension points, e.g. [my_pkg.] (docs/RELIABILITY.md)
trusted_targets: []
