from mtp.models.backbones import create_backbone, list_backbones, register_backbone  # noqa: F401
