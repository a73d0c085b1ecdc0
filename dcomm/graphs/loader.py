"""A user's own graph: a callable named by import path (``task.loader=my_pkg.graphs:load``) that
returns a PyG ``Data``; every mistake in the path or the returned graph is one :class:`DataError` line."""

from __future__ import annotations

import importlib
import inspect
from typing import Any, Callable

import torch
from torch import Tensor

from dcomm.data import DataError


def resolve_callable(path: str, where: str, *args: Any, error: type[Exception] = DataError,
                     **kwargs: Any) -> Callable[..., Any]:
    """The callable of ``"package.module:function"`` (an attribute path after the colon may be dotted),
    checked to accept ``(*args, **kwargs)``; every mistake is one ``error`` line that starts with ``where``.

    Raises:
        error: the module does not import, has no such attribute, it is not callable, or it does not
            take those arguments.
    """
    module_name, _, attr = path.partition(":")
    if not module_name or not attr:
        raise error(f"{where}: expected 'package.module:function'")
    try:
        obj: Any = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and (module_name == exc.name or module_name.startswith(exc.name + ".")):
            raise error(f"{where}: no module named {exc.name!r} (is its folder on PYTHONPATH?)") from exc
        raise error(f"{where}: importing {module_name} failed: {exc}") from exc
    except Exception as exc:  # a syntax error or a failing import inside the user's module
        raise error(f"{where}: importing {module_name} failed: {type(exc).__name__}: {exc}") from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise error(f"{where}: {getattr(obj, '__name__', module_name)} has no attribute {part!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise error(f"{where}: {module_name}.{attr} is not callable (a {type(obj).__name__})")
    try:
        inspect.signature(obj).bind(*args, **kwargs)
    except TypeError as exc:
        takes = ", ".join([*map(repr, args), *(f"{k}=..." for k in kwargs)]) or "no arguments"
        raise error(f"{where}: {module_name}.{attr} must take {'no arguments' if not (args or kwargs) else takes} "
                    f"({exc})") from exc
    except ValueError:  # a builtin without a signature: its call will tell
        pass
    return obj


def resolve_loader(path: str) -> Callable[[], Any]:
    """The graph loader of ``task.loader`` (:func:`resolve_callable`, a callable of no arguments).

    Raises:
        DataError: the module does not import, has no such attribute, or it is not a callable of no
            arguments.
    """
    return resolve_callable(path, f"task.loader={path}")


def _tensor(data: Any, key: str, where: str) -> Tensor:
    value = getattr(data, key, None)
    if not isinstance(value, Tensor):
        raise DataError(f"{where}: the graph's {key} must be a tensor, got {type(value).__name__}")
    return value


def check_graph(data: Any, where: str) -> Any:
    """``data`` if it is a PyG ``Data`` with float ``x`` ``[N, F]``, integer ``y`` ``[N]`` (classes
    from 0) and integer ``edge_index`` ``[2, E]`` (node ids in ``[0, N)``, an edge that is no self-loop
    among them: the model adds its own self-loops, which send nothing); ``x`` becomes
    float32 and ``y``, ``edge_index`` long. The masks are checked by the split
    (:func:`dcomm.graphs.splits.check_masks`)."""
    from torch_geometric.data import Data

    if not isinstance(data, Data):
        raise DataError(f"{where} returned a {type(data).__name__}, expected a torch_geometric.data.Data "
                        f"with x, y and edge_index")
    x, y, edge_index = (_tensor(data, k, where) for k in ("x", "y", "edge_index"))
    if x.dim() != 2 or not x.is_floating_point():
        raise DataError(f"{where}: x must be a float tensor [nodes, features], got {x.dtype} {tuple(x.shape)}")
    nodes = x.size(0)
    if y.dim() != 1 or y.numel() != nodes or y.is_floating_point() or y.dtype == torch.bool:
        raise DataError(f"{where}: y must be an integer tensor of shape ({nodes},) (a class per node), got "
                        f"{y.dtype} {tuple(y.shape)}")
    if nodes and int(y.min()) < 0:
        raise DataError(f"{where}: y must hold classes 0, 1, ..., got {int(y.min())}")
    if edge_index.dim() != 2 or edge_index.size(0) != 2 or edge_index.is_floating_point() \
            or edge_index.dtype == torch.bool:
        raise DataError(f"{where}: edge_index must be an integer tensor [2, edges], got {edge_index.dtype} "
                        f"{tuple(edge_index.shape)}")
    if not bool((edge_index[0] != edge_index[1]).any()):
        raise DataError(f"{where}: the graph has no edges between two nodes (nothing would be sent)")
    if int(edge_index.min()) < 0 or int(edge_index.max()) >= nodes:
        raise DataError(f"{where}: edge_index holds node ids outside 0..{nodes - 1}")
    data.x, data.y, data.edge_index = x.float(), y.long(), edge_index.long()
    return data


def load_user_graph(path: str) -> Any:
    """The graph of the loader ``path``, checked (:func:`check_graph`). What the loader itself raises
    propagates as it is."""
    return check_graph(resolve_loader(path)(), f"task.loader={path}")


__all__ = ["check_graph", "load_user_graph", "resolve_callable", "resolve_loader"]
