//! `tgm convert INPUTS --shard K/N --parts DIR`: one shard's share of a batch, converted into a
//! part (see [`crate::dataset::part`]) by the same per-session conversion as a plain convert.
//!
//! Every shard lists the whole batch and deals it out the same way, so no scheduler is needed:
//! a batch engine (a Slurm job array, a Kubernetes Indexed Job, GNU parallel) runs N of these
//! with K = its task index, and one `tgm merge` makes the dataset.

use super::{check_map, convert_sessions, lost_data, worker_pool, ConvertOptions, Input};
use super::{configuration, ProgressHooks};
use crate::dataset::manifest::{hash_json, table_outputs, Tool};
use crate::dataset::part::{Listing, Part, PartInput, PartTables, Shard};
use crate::dataset::{Manifest, FORMAT_VERSION};
use crate::status::Outcome;
use crate::storage::output::{Destination, PART};
use crate::storage::Location;
use anyhow::{Context, Result};
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// What a shard wrote.
#[derive(Debug, Clone)]
pub struct ShardReport {
    pub part: Part,
    /// The part folder, or prefix.
    pub destination: Location,
    pub outcome: Outcome,
}

/// The inputs of `shard`, in name order. The batch is dealt out largest first (by the size
/// listed, ties by name), each input to the shard with the fewest bytes so far (ties: the lowest
/// index): conversion time follows a recording's size, so the shards finish close together
/// however unevenly the sessions' lengths are spread, and every shard that lists the same
/// inputs deals them out the same way.
pub fn share(inputs: &[Input], shard: Shard) -> Vec<&Input> {
    let mut order: Vec<usize> = (0..inputs.len()).collect();
    order.sort_by(|&a, &b| {
        (Reverse(inputs[a].size), &inputs[a].name).cmp(&(Reverse(inputs[b].size), &inputs[b].name))
    });
    // The least loaded shard on top: (bytes so far, index), smallest first.
    let mut loads: BinaryHeap<Reverse<(u64, u32)>> =
        (0..shard.count).map(|index| Reverse((0, index))).collect();
    let mut mine = Vec::new();
    for ordinal in order {
        let Some(Reverse((load, index))) = loads.pop() else {
            break;
        };
        if index == shard.index {
            mine.push(ordinal);
        }
        loads.push(Reverse((load + inputs[ordinal].size, index)));
    }
    mine.sort_unstable();
    mine.into_iter().map(|ordinal| &inputs[ordinal]).collect()
}

/// The listing every shard of a batch must share: the inputs' names and sizes.
pub fn listing(inputs: &[Input]) -> Result<Listing> {
    let names_and_sizes: Vec<(&str, u64)> = inputs
        .iter()
        .map(|input| (input.name.as_str(), input.size))
        .collect();
    Ok(Listing {
        inputs: inputs.len() as u64,
        blake3: hash_json(&names_and_sizes)?,
    })
}

/// Convert `shard`'s share of `inputs` (the whole batch, from [`super::find_inputs`]) into the
/// part `parts_dir/part-K-of-N`, written complete or not at all.
pub fn convert_shard(
    inputs: &[Input],
    shard: Shard,
    parts_dir: &Location,
    options: &ConvertOptions,
    progress: &ProgressHooks,
) -> Result<ShardReport> {
    let listing = listing(inputs)?;
    let share = share(inputs, shard);
    check_map(&share, options)?;
    let configuration = configuration(options)?;
    let configuration_hash = Manifest::new("mcap", configuration.clone())?.configuration_hash;
    let staging = Destination::begin(&parts_dir.join(&shard.part_name()), &PART, options.replace)?;
    let pool = worker_pool(options)?;
    let sessions = convert_sessions(&share, staging.dir(), options, progress, &pool);
    let mut part_inputs = Vec::with_capacity(sessions.len());
    for session in sessions {
        let tables = match &session.tables {
            Some((dir, rows)) => Some(PartTables {
                folder: dir
                    .file_name()
                    .context("a session's tables are in a folder of the part")?
                    .to_string_lossy()
                    .into_owned(),
                files: table_outputs(dir, [rows.graphs, rows.nodes, rows.edges])?,
            }),
            None => None,
        };
        part_inputs.push(PartInput {
            entry: session.entry,
            tables,
        });
    }
    let part = Part {
        format: crate::dataset::part::part_format(),
        format_version: FORMAT_VERSION,
        tool: Tool::this(),
        source: "mcap".into(),
        configuration,
        configuration_hash,
        strict: options.strict,
        shard,
        listing,
        inputs: part_inputs,
    };
    part.write(staging.dir())?;
    let destination = staging.location();
    staging.commit()?;
    let lost = part.inputs.iter().any(|input| lost_data(&input.entry));
    Ok(ShardReport {
        part,
        destination,
        outcome: if lost {
            Outcome::DataLoss
        } else {
            Outcome::Clean
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(sizes: &[u64]) -> Vec<Input> {
        sizes
            .iter()
            .enumerate()
            .map(|(i, &size)| Input {
                location: Location::Local(format!("/r/{i}.mcap").into()),
                name: format!("{i}.mcap"),
                size,
            })
            .collect()
    }

    fn names(inputs: &[&Input]) -> Vec<String> {
        inputs.iter().map(|input| input.name.clone()).collect()
    }

    #[test]
    fn inputs_are_dealt_largest_first_to_the_least_loaded_shard() {
        // Sizes 10, 70, 40, 40, 30, 20 over two shards, dealt by hand: 70 -> 0; 40 (2.mcap,
        // the lower name) -> 1 (0 < 70); 40 (3.mcap) -> 1 (40 < 70); 30 -> 0 (70 < 80);
        // 20 -> 1 (80 < 100); 10 -> 0 (100 = 100: the lower index).
        let inputs = batch(&[10, 70, 40, 40, 30, 20]);
        let zero = share(&inputs, Shard { index: 0, count: 2 });
        let one = share(&inputs, Shard { index: 1, count: 2 });
        assert_eq!(names(&zero), ["0.mcap", "1.mcap", "4.mcap"]);
        assert_eq!(names(&one), ["2.mcap", "3.mcap", "5.mcap"]);
        // One shard: everything, in name order.
        assert_eq!(share(&inputs, Shard::WHOLE).len(), 6);
        // More shards than inputs: the last ones are empty.
        let many = Shard { index: 7, count: 8 };
        assert!(share(&inputs, many).is_empty());
    }

    #[test]
    fn every_input_is_in_exactly_one_share() {
        let sizes: Vec<u64> = (0..50u64).map(|i| (i * 37) % 11 + 1).collect();
        let inputs = batch(&sizes);
        for count in [1, 2, 3, 4, 7, 64] {
            let mut seen: Vec<String> = (0..count)
                .flat_map(|index| names(&share(&inputs, Shard { index, count })))
                .collect();
            seen.sort();
            let mut all: Vec<String> = inputs.iter().map(|input| input.name.clone()).collect();
            all.sort();
            assert_eq!(seen, all, "{count} shards");
        }
    }
}
