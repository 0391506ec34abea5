//! The `tgm.session` metadata record: session facts and the roster (contract section 1,
//! `schemas/tgm.session.json`).

use crate::model::SessionInfo;

/// The largest group a roster may name. The contract is about groups of 2 to 6; this leaves
/// headroom while keeping a session's state small (it grows with the square of the group: one
/// edge per ordered pair), so a mistaken or hostile roster cannot exhaust memory.
pub const MAX_GROUP_SIZE: usize = 32;

/// Why a `tgm.session` record cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct RosterProblem(pub String);

/// Turns the key/value pairs of a `tgm.session` record into session facts.
///
/// The roster must be what the schema says: comma-separated ids with no spaces and no duplicates.
/// More rules keep the later stages well defined: at least two participants (the balance
/// features divide by |P| − 1), at most [`MAX_GROUP_SIZE`], and no participant called `group`,
/// which `tgm.RobotAction` uses for the whole group.
pub fn session_info(entries: &[(&str, &str)]) -> Result<SessionInfo, RosterProblem> {
    let value = |key: &str| -> Result<Option<&str>, RosterProblem> {
        let mut values = entries.iter().filter(|(k, _)| *k == key).map(|(_, v)| *v);
        let first = values.next();
        if values.next().is_some() {
            return Err(RosterProblem(format!("key `{key}` appears more than once")));
        }
        Ok(first)
    };
    let session_id =
        value("session_id")?.ok_or_else(|| RosterProblem("no `session_id` key".into()))?;
    if session_id.is_empty() {
        return Err(RosterProblem("`session_id` is empty".into()));
    }
    let roster =
        value("participants")?.ok_or_else(|| RosterProblem("no `participants` key".into()))?;
    let participants = parse_roster(roster)?;
    Ok(SessionInfo {
        session_id: session_id.to_owned(),
        participants,
        task: value("task")?.map(str::to_owned),
        site: value("site")?.map(str::to_owned),
    })
}

/// Session facts given from outside the file must hold to the same rules as a `tgm.session`
/// record's.
pub fn check(session: &SessionInfo) -> Result<(), RosterProblem> {
    if session.session_id.is_empty() {
        return Err(RosterProblem("`session_id` is empty".into()));
    }
    let roster = session.participants.join(",");
    check_roster(session.participants.iter().map(String::as_str), &roster).map(drop)
}

/// A roster written as the `tgm.session` record writes it: comma-separated ids in seat order.
pub fn parse_roster(roster: &str) -> Result<Vec<String>, RosterProblem> {
    check_roster(roster.split(','), roster)
}

/// The roster rules, for ids one by one; `roster` is the whole list, as reports name it.
fn check_roster<'a>(
    ids: impl IntoIterator<Item = &'a str>,
    roster: &str,
) -> Result<Vec<String>, RosterProblem> {
    let ids: Vec<&str> = ids.into_iter().collect();
    let size = ids.len();
    if size > MAX_GROUP_SIZE {
        return Err(RosterProblem(format!(
            "`participants` lists {size} ids; a group has 2 to {MAX_GROUP_SIZE} participants"
        )));
    }
    let mut participants: Vec<String> = Vec::new();
    for id in ids {
        if id.is_empty() {
            return Err(RosterProblem(format!(
                "`participants` = {roster:?} has an empty id"
            )));
        }
        if id.contains(',') {
            return Err(RosterProblem(format!(
                "`participants` = {roster:?}: id {id:?} contains a comma"
            )));
        }
        if id.chars().any(char::is_whitespace) {
            return Err(RosterProblem(format!(
                "`participants` = {roster:?}: id {id:?} contains whitespace"
            )));
        }
        if id == "group" {
            return Err(RosterProblem(
                "`group` cannot be a participant id: tgm.RobotAction uses it for the whole group"
                    .into(),
            ));
        }
        if participants.iter().any(|p| p == id) {
            return Err(RosterProblem(format!(
                "`participants` = {roster:?} lists {id:?} twice"
            )));
        }
        participants.push(id.to_owned());
    }
    if participants.len() < 2 {
        return Err(RosterProblem(format!(
            "`participants` = {roster:?}: a group has 2 to {MAX_GROUP_SIZE} participants"
        )));
    }
    Ok(participants)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_full_record_in_seat_order() {
        let info = session_info(&[
            ("participants", "p2,p0,p1"),
            ("session_id", "s1"),
            ("task", "brainstorming"),
            ("site", "simulated"),
        ])
        .expect("valid");
        assert_eq!(info.participants, ["p2", "p0", "p1"]);
        assert_eq!(info.node_index("p0"), Some(1));
        assert_eq!(info.session_id, "s1");
        assert_eq!(info.task.as_deref(), Some("brainstorming"));
        assert_eq!(info.site.as_deref(), Some("simulated"));
    }

    #[test]
    fn optional_keys_may_be_missing() {
        let info = session_info(&[("session_id", "s"), ("participants", "a,b")]).expect("valid");
        assert_eq!(info.task, None);
        assert_eq!(info.site, None);
    }

    #[test]
    fn rejects_broken_rosters() {
        for roster in ["", "p0", "p0,,p1", "p0, p1", "p0,p1,p0", "p0,group"] {
            assert!(
                session_info(&[("session_id", "s"), ("participants", roster)]).is_err(),
                "{roster:?} should be rejected"
            );
        }
    }

    #[test]
    fn takes_two_to_thirty_two_participants() {
        let roster = |size: usize| {
            (0..size)
                .map(|i| format!("p{i}"))
                .collect::<Vec<_>>()
                .join(",")
        };
        for size in [2, 32] {
            let info = session_info(&[("session_id", "s"), ("participants", &roster(size))])
                .expect("within the limit");
            assert_eq!(info.participants.len(), size);
        }
        for size in [1, 33, 1000] {
            let problem = session_info(&[("session_id", "s"), ("participants", &roster(size))])
                .expect_err("outside the limit");
            assert!(problem.0.contains("2 to 32"), "{size}: {}", problem.0);
        }
    }

    #[test]
    fn rejects_missing_or_repeated_keys() {
        assert!(session_info(&[("participants", "a,b")]).is_err());
        assert!(session_info(&[("session_id", "s")]).is_err());
        assert!(session_info(&[("session_id", ""), ("participants", "a,b")]).is_err());
        assert!(session_info(&[
            ("session_id", "s"),
            ("session_id", "t"),
            ("participants", "a,b")
        ])
        .is_err());
    }
}
