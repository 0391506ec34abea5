"""Check the loading recipes of examples/python/ against the contract (SPEC sections 4 and 6) on
a dataset, each value compared with the tables read row by row with pyarrow.

Usage: python3 check_recipes.py RECIPES_DIR DATASET

Prints one line per check; the torch parts run only where torch_geometric / dgl are installed,
and say SKIPPED otherwise.
"""
import subprocess
import sys
from collections import defaultdict

import numpy as np
import pyarrow.parquet as pq

recipes, dataset = sys.argv[1], sys.argv[2]
sys.path.insert(0, recipes)

import load_polars  # noqa: E402
import tgm_arrays  # noqa: E402

NODE = [
    "balance", "speech_share", "turn_speaking", "turn_gazed", "gazed_now",
    "energy_mean", "energy_std", "energy_min", "energy_max",
    "pitch_mean", "pitch_std", "pitch_min", "pitch_max",
]
EDGE = ["facing_mean", "facing_std", "facing_min", "facing_max", "distance"]


def rows(name):
    return pq.read_table(f"{dataset}/{name}.parquet").to_pylist()


def zero_if_null(value):
    return 0.0 if value is None else value


graphs = rows("graphs")
nodes_of = defaultdict(list)
for row in rows("nodes"):
    nodes_of[row["graph_id"]].append(row)
edges_of = defaultdict(list)
for row in rows("edges"):
    edges_of[row["graph_id"]].append(row)

arrays = tgm_arrays.graph_arrays(dataset)
assert len(arrays) == len(graphs), (len(arrays), len(graphs))
null_what = 0
for graph, row in zip(arrays, graphs):
    size = row["group_size"]
    assert graph["graph_id"] == row["graph_id"] and graph["session_id"] == row["session_id"]
    x = graph["x"]
    assert x.dtype == np.float32 and x.shape == (size, 13), (x.dtype, x.shape)
    node_rows = sorted(nodes_of[row["graph_id"]], key=lambda n: n["node_index"])
    expected_x = np.array([[zero_if_null(n[f]) for f in NODE] for n in node_rows], np.float32)
    assert np.array_equal(x, expected_x), row["graph_id"]
    edge_index = graph["edge_index"]
    pairs = []
    for i in range(size):
        for j in range(i + 1, size):
            pairs += [(i, j), (j, i)]
    assert edge_index.dtype == np.int64 and edge_index.shape == (2, len(pairs)), edge_index.shape
    assert [tuple(p) for p in edge_index.T.tolist()] == pairs, edge_index
    edge_attr = graph["edge_attr"]
    expected_e = np.array(
        [[zero_if_null(e[f]) for f in EDGE] for e in edges_of[row["graph_id"]]], np.float32
    ).reshape(len(pairs), 5)
    assert edge_attr.dtype == np.float32 and np.array_equal(edge_attr, expected_e)
    u = graph["u"]
    assert u.dtype == np.float32 and u.shape == (1, 2)
    assert u.tolist() == [[np.float32(row["gaze_change_share"]), np.float32(row["group_balance"])]]
    for label in ("y_who", "y_what"):
        assert graph[label].dtype == np.int64 and graph[label].shape == (1,), graph[label]
    assert graph["y_who"][0] == row["y_who"] and 0 <= row["y_who"] < size
    if row["y_what"] is None:
        null_what += 1
        assert graph["y_what"][0] == -1
        # SPEC section 5: y_what is null exactly at topic questions.
        assert row["robot_what"] == "topic", row
    else:
        assert graph["y_what"][0] == row["y_what"] and 0 <= row["y_what"] <= 3
        assert row["robot_what"] != "topic", row
assert 0 < null_what < len(graphs), f"{null_what} null y_what of {len(graphs)}: not a useful test"
print(f"tgm_arrays: {len(arrays)} graph(s), {null_what} y_what -1: ok")

frames = load_polars.load(dataset)
assert [frame.height for frame in frames] == [
    len(graphs), sum(map(len, nodes_of.values())), sum(map(len, edges_of.values()))
]
per_session = defaultdict(int)
sizes = {}
for row in graphs:
    per_session[row["session_id"]] += 1
    sizes[row["session_id"]] = row["group_size"]
counts = load_polars.decisions_per_session(frames[0])
assert counts.rows() == [(s, sizes[s], n) for s, n in sorted(per_session.items())], counts
labels = load_polars.labels(frames[0])
assert str(labels.schema["y_who"]) == "Int64" and str(labels.schema["y_what"]) == "Int64"
assert labels["y_what"].to_list() == [
    -1 if row["y_what"] is None else row["y_what"] for row in graphs
]
print(f"load_polars: {len(per_session)} session(s): ok")

for recipe in ("load_polars.py", "load_pyg.py", "load_dgl.py"):
    run = subprocess.run(
        [sys.executable, f"{recipes}/{recipe}", dataset], capture_output=True, text=True
    )
    assert run.returncode == 0, f"{recipe}:\n{run.stdout}\n{run.stderr}"
    last = run.stdout.strip().splitlines()[-1]
    print(f"{recipe}: {last}")
