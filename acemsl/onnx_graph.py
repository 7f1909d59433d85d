"""Reading an exported policy's ONNX graph without building a network: its constant tensors and how its
CNN standardises the frames (``NetworkConfig.input_norm``). Below the config layer (``acemsl.registry``
reads a file's ``input_norm`` when it starts a stage); :mod:`acemsl.export` imports the weights."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["graph_constants", "input_norm_of", "onnx_input_norm"]


def graph_constants(graph) -> dict[str, np.ndarray]:
    """A graph's constant tensors (initializers, Constant nodes, and Identity nodes of either: the exporter
    shares equal initializers, such as two zero biases, through them) by name."""
    from onnx import numpy_helper

    const = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    for node in graph.node:  # in topological order
        if node.op_type == "Constant" and node.attribute and node.attribute[0].name == "value":
            const[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
        elif node.op_type == "Identity" and node.input and node.input[0] in const:
            const[node.output[0]] = const[node.input[0]]
    return const


def input_norm_of(graph, const: dict) -> str:
    """``NetworkConfig.input_norm`` of an exported CNN: "none" without a standardisation (ReduceMean),
    "both" where the first convolution reads 6 channels (the frame as rendered and standardised), else
    "channel"."""
    if not any(n.op_type == "ReduceMean" for n in graph.node):
        return "none"
    convs = [n for n in graph.node if n.op_type == "Conv"]
    w = const.get(convs[0].input[1]) if convs and len(convs[0].input) > 1 else None
    return "both" if w is not None and w.ndim == 4 and w.shape[1] == 6 else "channel"


def onnx_input_norm(path: str | Path) -> str | None:
    """The ``net.input_norm`` of the CNN in the ONNX file ``path`` (None where the file cannot be read
    as ONNX: :func:`acemsl.export.import_onnx_policy` then says what is wrong with it)."""
    import onnx

    try:
        graph = onnx.load(str(path)).graph
    except Exception:  # noqa: BLE001 - any unreadable file: the import reports it
        return None
    return input_norm_of(graph, graph_constants(graph))
