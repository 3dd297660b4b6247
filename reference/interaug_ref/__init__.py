"""PyTorch reference of the interaug model (see ../shared/MODEL.md)."""
