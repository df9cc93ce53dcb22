"""Loading and running the shipped TFLite networks with LiteRT (``ai-edge-litert``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._stderr import quiet_stderr

__all__ = ["MODEL_DIR", "MODEL_VARIANTS", "Network", "load_network", "model_path", "run"]

#: Where the ``.tflite`` files are shipped (``models/SOURCE.md`` says where they come from).
MODEL_DIR = Path(__file__).with_name("models")

#: The two sizes of each network: MediaPipe's ``model_complexity`` 1 (``full``) and 0 (``lite``).
MODEL_VARIANTS = ("full", "lite")


def model_path(network: str, variant: str) -> Path:
    """The shipped file of ``network`` (``"palm_detection"`` or ``"hand_landmark"``)."""
    if variant not in MODEL_VARIANTS:
        raise ValueError(f"model variant must be one of {MODEL_VARIANTS}, got {variant!r}")
    return MODEL_DIR / f"{network}_{variant}.tflite"


@dataclass(frozen=True)
class Network:
    """A loaded network: the interpreter and where its tensors are.

    Attributes
    ----------
    name : str
        The model file's stem (``palm_detection_full``, ...).
    interpreter : ai_edge_litert.interpreter.Interpreter
    input_index : int
    input_size : tuple (width, height), pixels
    output_index : tuple of int
        The outputs in the model's order (the order MediaPipe's graphs split them in).
    """

    name: str
    interpreter: object
    input_index: int
    input_size: tuple[int, int]
    output_index: tuple[int, ...]


def load_network(path: str | Path, *, num_threads: int = 1) -> Network:
    """Load a ``.tflite`` file into a LiteRT interpreter (XNNPACK on the CPU).

    Parameters
    ----------
    path : str or Path
    num_threads : int
        Threads the interpreter may use.
    """
    from ai_edge_litert.interpreter import Interpreter

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such model file")
    with quiet_stderr():  # LiteRT logs "INFO: Created ... XNNPACK delegate" on fd 2
        interpreter = Interpreter(model_path=str(path), num_threads=num_threads)
        interpreter.allocate_tensors()
    (inp,) = interpreter.get_input_details()
    _, h, w, _ = (int(v) for v in inp["shape"])
    outputs = tuple(int(d["index"]) for d in interpreter.get_output_details())
    return Network(path.stem, interpreter, int(inp["index"]), (w, h), outputs)




def run(network: Network, tensor: np.ndarray) -> list[np.ndarray]:
    """Run the network on one input tensor, shape (1, H, W, 3), float32; its outputs, copied."""
    it = network.interpreter
    it.set_tensor(network.input_index, tensor)
    it.invoke()
    return [it.get_tensor(i) for i in network.output_index]
