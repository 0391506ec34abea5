//! Session facts from outside the file (`SessionSource::Given`), as a topic map would give them.

mod common;

use common::fixture;
use tgm::model::SessionInfo;
use tgm::record::{DiagnosticKind, Recording, SessionSource};

fn session(participants: &[&str]) -> SessionInfo {
    SessionInfo {
        session_id: "given-1".into(),
        participants: participants.iter().map(|id| id.to_string()).collect(),
        task: None,
        site: None,
    }
}

#[test]
fn given_facts_stand_in_for_a_missing_session_record() {
    // Whole but for its tgm.session record, a dyad of p0 and p1 (fixtures/README.md).
    let path = fixture("broken/no_session.mcap");
    let from_file = Recording::open(&path).expect("open");
    assert!(from_file.session().is_none());
    assert_eq!(
        from_file
            .diagnostics()
            .count(DiagnosticKind::MissingSessionMetadata),
        1
    );

    let given = session(&["p0", "p1"]);
    let mut recording =
        Recording::open_with(&path, SessionSource::Given(given.clone())).expect("open");
    assert_eq!(recording.session(), Some(&given));
    let mut events = 0u64;
    let stats = recording.replay(|_| events += 1);
    // Every message of the file is on a contract schema and whole, so every one is an event.
    assert!(events > 0);
    assert_eq!(stats.messages_used, events);
    assert_eq!(stats.messages_read, events);
    assert!(
        recording.diagnostics().is_empty(),
        "{:?}",
        recording.diagnostics()
    );
}

#[test]
fn given_facts_are_held_to_the_roster_rules() {
    let path = fixture("dyad.mcap");
    for roster in [
        &["p0"][..],
        &["p0", "p0"],
        &["p0", "group"],
        &["p0", "p 1"],
        &["p0,p1", "p2"],
    ] {
        let recording =
            Recording::open_with(&path, SessionSource::Given(session(roster))).expect("open");
        assert!(recording.session().is_none(), "{roster:?}");
        assert_eq!(
            recording.diagnostics().count(DiagnosticKind::BadRoster),
            1,
            "{roster:?}"
        );
    }
}
