"""Load a tgm dataset as PyTorch Geometric `Data` objects, one per decision.

Usage: python3 examples/python/load_pyg.py DATASET

The arrays come from `tgm_arrays.graph_arrays` (pyarrow + numpy, see its doc for dtypes and the
-1 of a null `y_what`); this file adds only the torch wrapper. Without torch_geometric it builds
the arrays and says the torch part was skipped.
"""
import sys

from tgm_arrays import graph_arrays


def to_pyg(graph):
    """One decision's arrays as a `torch_geometric.data.Data`."""
    import torch
    from torch_geometric.data import Data

    return Data(
        x=torch.from_numpy(graph["x"]),
        edge_index=torch.from_numpy(graph["edge_index"]),
        edge_attr=torch.from_numpy(graph["edge_attr"]),
        u=torch.from_numpy(graph["u"]),
        y_who=torch.from_numpy(graph["y_who"]),
        y_what=torch.from_numpy(graph["y_what"]),
    )


def main(dataset):
    graphs = graph_arrays(dataset)
    print(f"{len(graphs)} graph(s) as arrays")
    try:
        import torch
        import torch_geometric  # noqa: F401
    except ImportError:
        print("SKIPPED the torch part: torch_geometric is not installed")
        return
    data = [to_pyg(graph) for graph in graphs]
    # The labels are what a classifier takes: int64, -1 ignored.
    logits = torch.zeros(len(data), 4)
    target = torch.cat([d.y_what for d in data])
    loss = torch.nn.functional.cross_entropy(logits, target, ignore_index=-1)
    print(f"{len(data)} Data object(s); cross_entropy on y_what of uniform logits: {loss:.4f}")


if __name__ == "__main__":
    main(sys.argv[1])
