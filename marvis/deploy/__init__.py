"""Running a trained model: ONNX export, INT8 quantisation, runtimes, predict and its speed bench."""
