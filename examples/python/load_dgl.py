"""Load a tgm dataset as DGL graphs, one per decision, with the labels beside them.

Usage: python3 examples/python/load_dgl.py DATASET

The arrays come from `tgm_arrays.graph_arrays` (pyarrow + numpy, see its doc for dtypes and the
-1 of a null `y_what`); this file adds only the DGL wrapper. Without dgl it builds the arrays and
says the torch part was skipped.
"""
import sys

from tgm_arrays import graph_arrays


def to_dgl(graph):
    """One decision's arrays as (a `dgl.DGLGraph` with ndata["x"], edata["e"], the globals u,
    y_who, y_what)."""
    import dgl
    import torch

    source, target = torch.from_numpy(graph["edge_index"])
    result = dgl.graph((source, target), num_nodes=len(graph["x"]))
    result.ndata["x"] = torch.from_numpy(graph["x"])
    result.edata["e"] = torch.from_numpy(graph["edge_attr"])
    return (
        result,
        torch.from_numpy(graph["u"]),
        torch.from_numpy(graph["y_who"]),
        torch.from_numpy(graph["y_what"]),
    )


def main(dataset):
    graphs = graph_arrays(dataset)
    print(f"{len(graphs)} graph(s) as arrays")
    try:
        import dgl  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        print("SKIPPED the torch part: dgl is not installed")
        return
    converted = [to_dgl(graph) for graph in graphs]
    print(f"{len(converted)} DGL graph(s)")


if __name__ == "__main__":
    main(sys.argv[1])
