"""A tgm dataset as per-decision numpy arrays, the part of the PyTorch Geometric and DGL recipes
that needs neither (only pyarrow and numpy).

Each decision (graph) becomes a dict:

    graph_id, session_id   the decision's ids (int, str)
    x          float32 (|P|, 13)  node features in contract order, nulls as 0.0
    edge_index int64   (2, E)     source row, target row; E = |P|(|P|-1), released edge order
    edge_attr  float32 (E, 5)     edge features, nulls as 0.0
    u          float32 (1, 2)     gaze_change_share, group_balance
    y_who      int64   (1,)       addressee, a node index
    y_what     int64   (1,)       0 look, 1 opinion, 2 ideas, 3 concerns; -1 where null (a topic
                                  question, or an unlabelled dataset): pass ignore_index=-1 to
                                  cross_entropy

Nulls become 0.0 as in the authors' loader (nan_to_num). Graphs come in graph_id order; the
tables store their rows in graph_id order, so each graph's nodes and edges are one slice.
"""
import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq

NODE_FEATURES = [
    "balance", "speech_share", "turn_speaking", "turn_gazed", "gazed_now",
    "energy_mean", "energy_std", "energy_min", "energy_max",
    "pitch_mean", "pitch_std", "pitch_min", "pitch_max",
]
EDGE_FEATURES = ["facing_mean", "facing_std", "facing_min", "facing_max", "distance"]
GLOBAL_FEATURES = ["gaze_change_share", "group_balance"]
NO_LABEL = -1


def _matrix(table, columns, dtype):
    """The columns as one (rows, len(columns)) array, nulls as 0."""
    return np.column_stack(
        [pc.fill_null(table.column(name), 0.0).to_numpy() for name in columns]
    ).astype(dtype).reshape(table.num_rows, len(columns))


def _integers(column, null=NO_LABEL):
    """The column as int64, nulls as `null`."""
    return pc.fill_null(column, null).to_numpy().astype(np.int64)


def graph_arrays(dataset):
    """Every decision of the dataset folder `dataset` as a dict of arrays (see the module doc)."""
    graphs = pq.read_table(f"{dataset}/graphs.parquet")
    nodes = pq.read_table(f"{dataset}/nodes.parquet")
    edges = pq.read_table(f"{dataset}/edges.parquet")

    graph_ids = _integers(graphs.column("graph_id"))
    node_graph = _integers(nodes.column("graph_id"))
    edge_graph = _integers(edges.column("graph_id"))
    # Each graph's rows: from its first to past its last, the tables being in graph_id order.
    node_start = np.searchsorted(node_graph, graph_ids, side="left")
    node_end = np.searchsorted(node_graph, graph_ids, side="right")
    edge_start = np.searchsorted(edge_graph, graph_ids, side="left")
    edge_end = np.searchsorted(edge_graph, graph_ids, side="right")

    x = _matrix(nodes, NODE_FEATURES, np.float32)
    node_index = _integers(nodes.column("node_index"))
    edge_attr = _matrix(edges, EDGE_FEATURES, np.float32)
    sources = _integers(edges.column("source"))
    targets = _integers(edges.column("target"))
    u = _matrix(graphs, GLOBAL_FEATURES, np.float32)
    y_who = _integers(graphs.column("y_who"))
    y_what = _integers(graphs.column("y_what"))
    session_ids = graphs.column("session_id").to_pylist()

    result = []
    for row, graph_id in enumerate(graph_ids):
        node_rows = slice(node_start[row], node_end[row])
        edge_rows = slice(edge_start[row], edge_end[row])
        order = np.argsort(node_index[node_rows], kind="stable")
        result.append({
            "graph_id": int(graph_id),
            "session_id": session_ids[row],
            "x": x[node_rows][order],
            "edge_index": np.stack([sources[edge_rows], targets[edge_rows]]),
            "edge_attr": edge_attr[edge_rows],
            "u": u[row:row + 1],
            "y_who": y_who[row:row + 1],
            "y_what": y_what[row:row + 1],
        })
    return result
