"""Policies for robots and for users: the onboard export (``torch.export``, ONNX) and the shipped policies."""
