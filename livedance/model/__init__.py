"""FACT: configuration (no dependencies), the torch model (train/export), the onnxruntime
runtime (live), and ONNX export."""
