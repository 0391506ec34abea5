"""Rebuild one decision's graph arrays from the three tables, as a PyTorch Geometric or DGL
loader would, and check them against the contract (docs/contract.md sections 4 and 6).

Usage: python3 rebuild_graph.py DATASET
"""
import sys

import pyarrow.compute as pc
import pyarrow.parquet as pq

NODE_FEATURES = [
    "balance", "speech_share", "turn_speaking", "turn_gazed", "gazed_now",
    "energy_mean", "energy_std", "energy_min", "energy_max",
    "pitch_mean", "pitch_std", "pitch_min", "pitch_max",
]
EDGE_FEATURES = ["facing_mean", "facing_std", "facing_min", "facing_max", "distance"]
GLOBAL_FEATURES = ["gaze_change_share", "group_balance"]


def graph_arrays(dataset, graph_id):
    graphs = pq.read_table(f"{dataset}/graphs.parquet", filters=[("graph_id", "=", graph_id)])
    nodes = pq.read_table(f"{dataset}/nodes.parquet", filters=[("graph_id", "=", graph_id)])
    edges = pq.read_table(f"{dataset}/edges.parquet", filters=[("graph_id", "=", graph_id)])
    nodes = nodes.sort_by("node_index")
    # x: |P| x 13, nulls as 0 (what the authors' loader does with nan_to_num)
    x = [[(v if v is not None else 0.0) for v in row]
         for row in zip(*[nodes.column(f).to_pylist() for f in NODE_FEATURES])]
    edge_index = [edges.column("source").to_pylist(), edges.column("target").to_pylist()]
    edge_attr = [[(v if v is not None else 0.0) for v in row]
                 for row in zip(*[edges.column(f).to_pylist() for f in EDGE_FEATURES])]
    u = [graphs.column(f)[0].as_py() for f in GLOBAL_FEATURES]
    y_who = graphs.column("y_who")[0].as_py()
    return graphs, x, edge_index, edge_attr, u, y_who


def main():
    dataset = sys.argv[1]
    graphs = pq.read_table(f"{dataset}/graphs.parquet")
    assert graphs.num_rows > 0, "no graphs"
    graph_id = graphs.column("graph_id")[graphs.num_rows // 2].as_py()
    row, x, edge_index, edge_attr, u, y_who = graph_arrays(dataset, graph_id)
    size = row.column("group_size")[0].as_py()
    assert len(x) == size and all(len(r) == 13 for r in x), x
    expected = []
    for i in range(size):
        for j in range(i + 1, size):
            expected += [(i, j), (j, i)]
    assert list(zip(*edge_index)) == expected, edge_index
    assert len(edge_attr) == size * (size - 1) and all(len(r) == 5 for r in edge_attr)
    assert len(u) == 2
    assert 0 <= y_who < size
    shares = [r[1] for r in x]
    assert abs(sum(shares) - 1.0) < 1e-9 or all(s == 0 for s in shares), shares
    nodes = pq.read_table(f"{dataset}/nodes.parquet")
    assert pc.sum(pc.equal(nodes.column("graph_id"), graph_id)).as_py() == size
    print(f"graph {graph_id}: {size} nodes, {len(edge_attr)} edges, y_who={y_who}: ok")


if __name__ == "__main__":
    main()
