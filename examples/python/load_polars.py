"""Load a tgm dataset with polars: the three tables, decisions per session, and the labels as
integers with -1 for a null `y_what` (a topic question).

Usage: python3 examples/python/load_polars.py DATASET
"""
import sys

import polars as pl

NO_LABEL = -1


def load(dataset):
    """(graphs, nodes, edges) as polars DataFrames, rows in graph_id order as stored."""
    return tuple(
        pl.read_parquet(f"{dataset}/{name}.parquet") for name in ("graphs", "nodes", "edges")
    )


def decisions_per_session(graphs):
    """session_id, group_size, decisions, in session-id order."""
    return (
        graphs.group_by("session_id", "group_size")
        .agg(pl.len().alias("decisions"))
        .sort("session_id")
    )


def labels(graphs):
    """graph_id, session_id, y_who, y_what as Int64, a null y_what as -1."""
    return graphs.select(
        "graph_id",
        "session_id",
        pl.col("y_who").cast(pl.Int64),
        pl.col("y_what").fill_null(NO_LABEL).cast(pl.Int64),
    )


def main(dataset):
    graphs, nodes, edges = load(dataset)
    sessions = decisions_per_session(graphs)
    print(sessions)
    print(labels(graphs).group_by("y_what").agg(pl.len()).sort("y_what"))
    print(
        f"{graphs.height} decision(s) in {sessions.height} session(s), {nodes.height} node "
        f"row(s), {edges.height} edge row(s)"
    )


if __name__ == "__main__":
    main(sys.argv[1])
