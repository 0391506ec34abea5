"""The figures of `tgm stats`, computed independently with pyarrow and plain Python.

    python3 dataset_stats.py dataset DIR    # a tgm dataset (graphs/nodes/edges.parquet)
    python3 dataset_stats.py released DIR   # a folder of the authors' released Parquet files

Prints JSON: per group size and per session the decisions and label counts, per feature the
rows, nulls, mean, population std, min, median and max (nulls left out), and the group sizes
and classes whose share of a group size's labelled decisions is under 5 % (group sizes with 1 to
19 labelled decisions are listed as too few to judge instead).
"""

import json
import statistics
import sys

import pyarrow.parquet as pq

NODE = ["balance", "speech_share", "turn_speaking", "turn_gazed", "gazed_now",
        "energy_mean", "energy_std", "energy_min", "energy_max",
        "pitch_mean", "pitch_std", "pitch_min", "pitch_max"]
EDGE = ["facing_mean", "facing_std", "facing_min", "facing_max", "distance"]
GLOBAL = ["gaze_change_share", "group_balance"]


def summary(values):
    present = [v for v in values if v is not None]
    out = {"rows": len(values), "nulls": len(values) - len(present)}
    if present:
        out.update(mean=statistics.fmean(present), std=statistics.pstdev(present),
                   min=min(present), median=statistics.median(present), max=max(present))
    else:
        out.update(mean=None, std=None, min=None, median=None, max=None)
    return out


def label_counts(rows):
    who, what = {}, {}
    for row in rows:
        who[row["y_who"]] = who.get(row["y_who"], 0) + 1
        what[row["y_what"]] = what.get(row["y_what"], 0) + 1
    return {
        "decisions": len(rows),
        "y_who": {str(k): v for k, v in who.items() if k is not None},
        "y_who_null": who.get(None, 0),
        "y_what": [what.get(c, 0) for c in range(4)],
        "y_what_null": what.get(None, 0),
    }


def grouped(graphs):
    by_size, by_session = {}, {}
    for row in graphs:
        by_size.setdefault(row["group_size"], []).append(row)
        by_session.setdefault(row["session"], []).append(row)
    sizes = {}
    for size, rows in sorted(by_size.items()):
        entry = label_counts(rows)
        entry["sessions"] = len({row["session"] for row in rows})
        sizes[str(size)] = entry
    sessions = {}
    for session, rows in sorted(by_session.items()):
        entry = label_counts(rows)
        entry["group_size"] = rows[0]["group_size"]
        sessions[session] = entry
    rare, few = [], []
    for size, entry in sizes.items():
        labelled = sum(entry["y_what"])
        if 0 < labelled < 20:
            few.append(int(size))
            continue
        for c, count in enumerate(entry["y_what"]):
            if labelled and count / labelled < 0.05:
                rare.append([int(size), c])
    return sizes, sessions, rare, few


def dataset(folder):
    graphs = pq.read_table(f"{folder}/graphs.parquet").to_pylist()
    for row in graphs:
        row["session"] = row["session_id"]
    nodes = pq.read_table(f"{folder}/nodes.parquet").to_pydict()
    edges = pq.read_table(f"{folder}/edges.parquet").to_pydict()
    features = {}
    for name in NODE + ["unevenness"]:
        features["node." + name] = summary(nodes[name])
    for name in EDGE:
        features["edge." + name] = summary(edges[name])
    for name in GLOBAL + ["group_unevenness"]:
        features["global." + name] = summary([row[name] for row in graphs])
    return graphs, features


def released(folder):
    graphs = pq.read_table(f"{folder}/decisions.parquet").to_pylist()
    context = pq.read_table(f"{folder}/decision_context.parquet").to_pylist()
    session_of = {row["decision_index"]: row["session"] for row in context}
    for row in graphs:
        row["session"] = session_of[row["decision_index"]]
    nodes = pq.read_table(f"{folder}/nodes.parquet").to_pydict()
    edges = pq.read_table(f"{folder}/edges.parquet").to_pydict()
    features = {}
    for index, name in enumerate(NODE):
        features["node." + name] = summary(nodes[f"feat_{index}"])
    for index, name in enumerate(EDGE):
        features["edge." + name] = summary(edges[f"feat_{index}"])
    for index, name in enumerate(GLOBAL):
        features["global." + name] = summary([row[f"global_{index}"] for row in graphs])
    return graphs, features


def main():
    mode, folder = sys.argv[1], sys.argv[2]
    graphs, features = (dataset if mode == "dataset" else released)(folder)
    sizes, sessions, rare, few = grouped(graphs)
    print(json.dumps({"group_sizes": sizes, "sessions": sessions, "features": features,
                      "rare_classes": rare, "few_labelled": few}))


main()
