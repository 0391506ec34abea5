//! The turn-taking model: who holds the floor when, for how long, and what the robot decides.
//!
//! The whole session is planned up front, in seconds from the session start. A plan is small
//! (a few entries per conversational turn, a few thousand for a 160-minute session), so the
//! high-rate streams (audio at 100 Hz, head poses at 30 Hz, gaze at 10 Hz) can be rendered from
//! it lazily, one tick at a time, without holding them in memory.
//!
//! The model, in brief:
//! - every participant has a talkativeness drawn from a log-normal distribution: talkative people
//!   are picked as next speaker more often and hold longer turns, so speech shares are uneven and
//!   differ between sessions;
//! - a turn is a run of talk spurts separated by short pauses; between turns there are gaps, and
//!   sometimes the next speaker starts before the current one has finished (overlap);
//! - listeners produce short backchannels ("mm-hm") while someone talks;
//! - the robot reaches a decision point whenever a participant takes the turn
//!   (`participant_turn`) and whenever it can take the turn itself (`robot_turn`: at the start,
//!   after a lapse into silence, when a topic has run its course, or by chance at a turn end).
//!   Its policy is random: the addressee is uniform over the participants (and the group for
//!   questions), the action is drawn with the shares the authors' robot logged in the released
//!   data (look 89 %, opinion 3.4 %, ideas 3.6 %, concerns 4.2 % of non-topic decisions); a topic
//!   question is asked when the current topic has run its planned length.

use super::policy::Utterances;
use crate::model::{ActionKind, Addressee, DecisionReason};
use crate::rng::Rng;

/// One participant's conversational habits.
#[derive(Debug, Clone)]
pub struct Persona {
    /// Relative chance of taking the floor; log-normal around 1.
    pub talkativeness: f64,
    /// Median length of this person's turns, seconds.
    pub turn_median: f64,
    /// Backchannels per second while someone else holds the floor.
    pub backchannel_rate: f64,
}

impl Persona {
    fn draw(rng: &mut Rng) -> Persona {
        let talkativeness = (0.8 * rng.normal()).exp();
        Persona {
            talkativeness,
            turn_median: 5.0 * talkativeness.sqrt(),
            backchannel_rate: rng.range(0.03, 0.12),
        }
    }
}

/// One stretch of a participant's speech (seconds from the session start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Talk {
    pub start: f64,
    pub end: f64,
    /// A short listener response that does not take the floor.
    pub backchannel: bool,
}

/// Who holds the conversational floor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Floor {
    Participant(usize),
    Robot,
}

/// One floor turn (seconds from the session start).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorTurn {
    pub start: f64,
    pub end: f64,
    pub holder: Floor,
}

/// A sparse event of the robot (seconds from the session start).
#[derive(Debug, Clone, PartialEq)]
pub enum RobotEvent {
    Decision(DecisionReason),
    Action {
        who: Addressee,
        what: ActionKind,
        utterance: Option<String>,
    },
    Topic {
        index: i64,
        question: String,
    },
}

/// A stretch of robot gaze on one target (`None` = no participant), from `start` until the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazeDwell {
    pub start: f64,
    pub target: Option<usize>,
}

/// The planned session.
#[derive(Debug, Clone)]
pub struct Plan {
    pub duration: f64,
    pub personas: Vec<Persona>,
    /// Per participant, time-ordered and non-overlapping.
    pub talk: Vec<Vec<Talk>>,
    /// Time-ordered, non-overlapping stretches in which the robot speaks.
    pub robot_speech: Vec<(f64, f64)>,
    /// Time-ordered floor turns (gaps between them are silence).
    pub floor: Vec<FloorTurn>,
    /// Time-ordered robot events.
    pub robot_events: Vec<(f64, RobotEvent)>,
    /// Time-ordered gaze dwells.
    pub gaze: Vec<GazeDwell>,
}

/// A speaking action the robot decided on while a participant held the floor: it is carried out
/// (and logged) when the floor becomes free.
struct PendingQuestion {
    who: Addressee,
    what: ActionKind,
}

/// What the planner does next.
enum Next {
    Robot { at: f64, reason: DecisionReason },
    Participant { who: usize, at: f64 },
}

struct Planner<'a> {
    rng: &'a mut Rng,
    group_size: usize,
    duration: f64,
    mean_topic_seconds: f64,
    utterances: Utterances,
    plan: Plan,
    /// When the current topic is due to be replaced.
    topic_due: f64,
    topic_count: i64,
    /// The latest robot event time: a new decision is never logged before the previous
    /// decision's action, so each decision's action comes before the next decision.
    last_robot_event: f64,
    /// Gaze focus set by each action, in time order: (time, addressee).
    focus: Vec<(f64, Addressee)>,
}

/// Share of look among the four non-topic actions and the three question kinds, from the
/// authors' released logs (2848 look, 108 opinion, 116 ideas, 134 concerns).
const ACTION_WEIGHTS: [(ActionKind, f64); 4] = [
    (ActionKind::Look, 2848.0),
    (ActionKind::Opinion, 108.0),
    (ActionKind::Ideas, 116.0),
    (ActionKind::Concerns, 134.0),
];

/// Plan a session of `duration` seconds for `group_size` participants.
pub fn plan(rng: &mut Rng, group_size: usize, duration: f64, mean_topic_minutes: f64) -> Plan {
    let personas: Vec<Persona> = (0..group_size).map(|_| Persona::draw(rng)).collect();
    let utterances = Utterances::new(rng);
    let mut planner = Planner {
        rng,
        group_size,
        duration,
        mean_topic_seconds: (mean_topic_minutes * 60.0).max(10.0),
        utterances,
        plan: Plan {
            duration,
            personas,
            talk: vec![Vec::new(); group_size],
            robot_speech: Vec::new(),
            floor: Vec::new(),
            robot_events: Vec::new(),
            gaze: Vec::new(),
        },
        topic_due: 0.0,
        topic_count: 0,
        last_robot_event: f64::NEG_INFINITY,
        focus: Vec::new(),
    };
    planner.run();
    planner.finish()
}

impl Planner<'_> {
    fn run(&mut self) {
        // The robot opens the session with the first topic question.
        let mut next = Next::Robot {
            at: self.rng.range(0.3, 0.8),
            reason: DecisionReason::RobotTurn,
        };
        let mut previous_speaker: Option<usize> = None;
        loop {
            let at = match next {
                Next::Robot { at, .. } | Next::Participant { at, .. } => at,
            };
            if at >= self.duration {
                break;
            }
            next = match next {
                Next::Robot { at, reason } => {
                    previous_speaker = None;
                    self.robot_turn(at, reason)
                }
                Next::Participant { who, at } => {
                    let new_turn = previous_speaker != Some(who);
                    previous_speaker = Some(who);
                    self.participant_turn(who, at, new_turn)
                }
            };
        }
    }

    fn topic_is_due(&self, at: f64) -> bool {
        at >= self.topic_due
    }

    fn decide(&mut self, at: f64, reason: DecisionReason) -> f64 {
        let at = at.max(self.last_robot_event + 0.1);
        self.push_event(at, RobotEvent::Decision(reason));
        at
    }

    fn push_event(&mut self, at: f64, event: RobotEvent) {
        self.last_robot_event = at;
        if at < self.duration {
            self.plan.robot_events.push((at, event));
        }
    }

    fn random_participant(&mut self) -> usize {
        self.rng.below(self.group_size)
    }

    /// The random policy's action: who and what (never `topic`; topics are due by time).
    fn random_action(&mut self) -> (Addressee, ActionKind) {
        let weights: Vec<f64> = ACTION_WEIGHTS.iter().map(|(_, w)| *w).collect();
        let what = ACTION_WEIGHTS[self.rng.weighted(&weights)].0;
        let who = if what != ActionKind::Look && self.rng.chance(0.15) {
            Addressee::Group
        } else {
            Addressee::Participant(self.random_participant())
        };
        (who, what)
    }

    /// Log an action and, if it speaks, the robot's speech; returns when the robot is done.
    fn act(&mut self, at: f64, who: Addressee, what: ActionKind) -> f64 {
        let utterance = match what {
            ActionKind::Look => None,
            ActionKind::Topic => Some(self.utterances.topic_question(self.rng)),
            _ => Some(self.utterances.question(what, self.rng)),
        };
        let speech_seconds = utterance.as_deref().map(speech_length);
        self.push_event(
            at,
            RobotEvent::Action {
                who,
                what,
                utterance: utterance.clone(),
            },
        );
        self.focus.push((at, who));
        if what == ActionKind::Topic {
            self.topic_count += 1;
            let question = utterance.unwrap_or_default();
            self.push_event(
                at,
                RobotEvent::Topic {
                    index: self.topic_count,
                    question,
                },
            );
            self.topic_due = at + self.mean_topic_seconds * self.rng.range(0.6, 1.4);
        }
        match speech_seconds {
            Some(seconds) => {
                let end = at + seconds;
                self.plan.robot_speech.push((at, end));
                self.plan.floor.push(FloorTurn {
                    start: at,
                    end,
                    holder: Floor::Robot,
                });
                end
            }
            None => at,
        }
    }

    /// Who answers the robot, and when.
    fn response_to(&mut self, who: Addressee, after: f64) -> Next {
        let answers = match who {
            Addressee::Participant(p) if self.rng.chance(0.85) => Some(p),
            Addressee::Participant(_) => None,
            Addressee::Group => Some(self.talkative_pick(None)),
        };
        match answers {
            Some(p) => Next::Participant {
                who: p,
                at: after + self.rng.log_normal(0.7, 0.4),
            },
            // Nobody answers: after a lapse the robot can take the turn again.
            None => Next::Robot {
                at: after + self.rng.range(2.5, 4.5),
                reason: DecisionReason::RobotTurn,
            },
        }
    }

    fn talkative_pick(&mut self, except: Option<usize>) -> usize {
        let weights: Vec<f64> = self
            .plan
            .personas
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if Some(i) == except {
                    0.0
                } else {
                    p.talkativeness
                }
            })
            .collect();
        self.rng.weighted(&weights)
    }

    fn robot_turn(&mut self, at: f64, reason: DecisionReason) -> Next {
        let decided = self.decide(at, reason);
        let acted = decided + self.rng.range(0.2, 0.5);
        let (who, what) = if self.topic_is_due(decided) {
            (Addressee::Group, ActionKind::Topic)
        } else {
            self.random_action()
        };
        let done = self.act(acted, who, what);
        if what == ActionKind::Look {
            // A look invites the person looked at, but anyone may pick the turn up.
            let speaker = match who {
                Addressee::Participant(p) if self.rng.chance(0.5) => p,
                _ => self.talkative_pick(None),
            };
            Next::Participant {
                who: speaker,
                at: done + self.rng.log_normal(1.0, 0.5),
            }
        } else {
            self.response_to(who, done)
        }
    }

    fn participant_turn(&mut self, who: usize, onset: f64, new_turn: bool) -> Next {
        let persona = self.plan.personas[who].clone();
        let length = self
            .rng
            .log_normal(persona.turn_median, 0.7)
            .clamp(0.6, 45.0);
        let spurts = self.spurts(onset, length);
        let end = spurts.last().map_or(onset + length, |s| s.end);
        self.insert_talk(who, &spurts);
        self.plan.floor.push(FloorTurn {
            start: onset,
            end,
            holder: Floor::Participant(who),
        });
        self.backchannels(who, &spurts);

        let mut pending = None;
        if new_turn {
            // The robot notices the new speaker after its voice-activity latency.
            let noticed = onset + self.rng.range(0.25, 0.6);
            let decided = self.decide(noticed, DecisionReason::ParticipantTurn);
            let chosen = decided + self.rng.range(0.15, 0.4);
            let (addressee, what) = self.random_action();
            if what == ActionKind::Look {
                self.act(chosen, addressee, what);
            } else {
                pending = Some(PendingQuestion {
                    who: addressee,
                    what,
                });
            }
        }
        // The robot never starts speaking before it decided what to say.
        let floor_free = end.max(self.last_robot_event + 0.05);
        if let Some(question) = pending {
            let start = floor_free + self.rng.range(0.3, 0.8);
            let done = self.act(start, question.who, question.what);
            return self.response_to(question.who, done);
        }
        if self.topic_is_due(floor_free) || self.rng.chance(0.15) {
            return Next::Robot {
                at: floor_free + self.rng.range(0.4, 1.2),
                reason: DecisionReason::RobotTurn,
            };
        }
        if self.rng.chance(0.06) {
            // A lapse: nobody picks the turn up, so the robot gets it.
            return Next::Robot {
                at: floor_free + self.rng.range(2.5, 4.0),
                reason: DecisionReason::RobotTurn,
            };
        }
        if self.rng.chance(0.12 * persona.talkativeness.min(2.0)) {
            // The same speaker goes on after a longer pause: no new turn.
            return Next::Participant {
                who,
                at: floor_free + self.rng.range(1.0, 2.0),
            };
        }
        let next = if self.group_size > 1 {
            self.talkative_pick(Some(who))
        } else {
            who
        };
        // Gap between turns: mostly short, sometimes negative (the next speaker starts early).
        let last_spurt = spurts.last().map_or(0.5, |s| s.end - s.start);
        let gap = self
            .rng
            .gaussian(0.3, 0.45)
            .clamp(-0.6_f64.max(-0.5 * last_spurt), 2.0);
        let at = if gap < 0.0 {
            end + gap
        } else {
            floor_free + gap
        };
        Next::Participant {
            who: next,
            at: at.max(onset + 0.3),
        }
    }

    /// Talk spurts of one turn of `length` seconds from `onset`.
    fn spurts(&mut self, onset: f64, length: f64) -> Vec<Talk> {
        let mut spurts = Vec::new();
        let mut at = onset;
        let end = onset + length;
        while at < end {
            let spurt = self.rng.log_normal(1.6, 0.6).clamp(0.25, 8.0).min(end - at);
            let spurt = spurt.max(0.25);
            spurts.push(Talk {
                start: at,
                end: at + spurt,
                backchannel: false,
            });
            at += spurt + self.rng.log_normal(0.4, 0.5).clamp(0.12, 1.2);
        }
        spurts
    }

    /// Add spurts to a participant's talk, merging with what is already there (a turn may start
    /// during the same person's backchannel).
    fn insert_talk(&mut self, who: usize, spurts: &[Talk]) {
        let talk = &mut self.plan.talk[who];
        for spurt in spurts {
            // Remove (absorb) any earlier backchannel that this spurt overlaps.
            while let Some(last) = talk.last() {
                if last.end > spurt.start {
                    let absorbed = *last;
                    talk.pop();
                    if absorbed.start < spurt.start {
                        talk.push(Talk {
                            start: absorbed.start,
                            end: spurt.start.max(absorbed.start + 0.05),
                            backchannel: absorbed.backchannel,
                        });
                        break;
                    }
                } else {
                    break;
                }
            }
            let start = talk.last().map_or(spurt.start, |l| spurt.start.max(l.end));
            if spurt.end > start {
                talk.push(Talk {
                    start,
                    end: spurt.end,
                    backchannel: false,
                });
            }
        }
    }

    /// Listener backchannels during the speaker's spurts.
    fn backchannels(&mut self, speaker: usize, spurts: &[Talk]) {
        for listener in 0..self.group_size {
            if listener == speaker {
                continue;
            }
            let rate = self.plan.personas[listener].backchannel_rate;
            for spurt in spurts {
                let mut at = spurt.start + self.rng.exponential(1.0 / rate);
                while at < spurt.end + 0.3 {
                    let length = self.rng.range(0.2, 0.6);
                    let fits = self.plan.talk[listener]
                        .last()
                        .is_none_or(|last| last.end + 0.2 < at);
                    if fits {
                        self.plan.talk[listener].push(Talk {
                            start: at,
                            end: at + length,
                            backchannel: true,
                        });
                    }
                    at += length + self.rng.exponential(1.0 / rate);
                }
            }
        }
    }

    /// Turn the action focus list into gaze dwells: the robot's gaze rests mostly on whom it
    /// addresses, with glances at the others ("gaze between p ∈ P with focus on p_who").
    fn gaze_dwells(&mut self) {
        let focus = std::mem::take(&mut self.focus);
        let mut dwells = vec![GazeDwell {
            start: 0.0,
            target: None,
        }];
        for (k, (start, who)) in focus.iter().enumerate() {
            let until = focus.get(k + 1).map_or(self.duration, |(next, _)| *next);
            let mut at = *start;
            let mut first = true;
            while at < until {
                let target = match who {
                    Addressee::Participant(p) if first || self.rng.chance(0.65) => Some(*p),
                    Addressee::Participant(_) => Some(self.random_participant()),
                    Addressee::Group if self.rng.chance(0.1) => None,
                    Addressee::Group => Some(self.random_participant()),
                };
                let length = if first {
                    self.rng.range(1.5, 4.0)
                } else {
                    self.rng.range(0.8, 3.0)
                };
                if dwells.last().map(|d| d.target) != Some(target) {
                    dwells.push(GazeDwell { start: at, target });
                }
                at += length;
                first = false;
            }
        }
        self.plan.gaze = dwells;
    }

    fn finish(mut self) -> Plan {
        self.gaze_dwells();
        let duration = self.duration;
        for talk in &mut self.plan.talk {
            talk.retain(|t| t.start < duration);
            for t in talk.iter_mut() {
                t.end = t.end.min(duration);
            }
        }
        self.plan
            .robot_speech
            .retain(|(start, _)| *start < duration);
        self.plan.floor.retain(|f| f.start < duration);
        self.plan.robot_events.sort_by(|a, b| a.0.total_cmp(&b.0));
        self.plan.floor.sort_by(|a, b| a.start.total_cmp(&b.start));
        self.plan
    }
}

/// How long the robot takes to say `text`: about 2.8 words per second plus a short wind-up.
fn speech_length(text: &str) -> f64 {
    let words = text.split_whitespace().count().max(1);
    0.4 + words as f64 / 2.8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan_for(seed: u64, group_size: usize, minutes: f64) -> Plan {
        let mut rng = Rng::new(seed);
        plan(&mut rng, group_size, minutes * 60.0, 3.0)
    }

    #[test]
    fn speech_length_counts_words() {
        // "What do you think?" = 4 words: 0.4 + 4 / 2.8 s.
        assert!((speech_length("What do you think?") - (0.4 + 4.0 / 2.8)).abs() < 1e-12);
    }

    #[test]
    fn talk_is_ordered_and_disjoint_per_participant() {
        for seed in 0..20 {
            let plan = plan_for(seed, 3, 10.0);
            for talk in &plan.talk {
                for pair in talk.windows(2) {
                    assert!(pair[0].end <= pair[1].start, "seed {seed}: {pair:?}");
                }
                assert!(talk
                    .iter()
                    .all(|t| t.start < t.end && t.end <= plan.duration));
            }
        }
    }

    #[test]
    fn every_decision_has_its_action_before_the_next_decision() {
        for seed in 0..20 {
            let plan = plan_for(seed, 4, 15.0);
            let mut open_decision = false;
            let mut decisions = 0;
            for (_, event) in &plan.robot_events {
                match event {
                    RobotEvent::Decision(_) => {
                        assert!(
                            !open_decision,
                            "seed {seed}: two decisions without an action"
                        );
                        open_decision = true;
                        decisions += 1;
                    }
                    RobotEvent::Action { .. } => open_decision = false,
                    RobotEvent::Topic { .. } => {}
                }
            }
            // One decision per conversational turn: a 15-minute session has dozens.
            assert!(decisions > 40, "seed {seed}: {decisions} decisions");
        }
    }

    #[test]
    fn the_first_robot_event_opens_topic_one_and_topics_count_up() {
        let plan = plan_for(3, 2, 20.0);
        let first_action = plan
            .robot_events
            .iter()
            .find(|(_, e)| matches!(e, RobotEvent::Action { .. }));
        assert!(matches!(
            first_action,
            Some((
                _,
                RobotEvent::Action {
                    what: ActionKind::Topic,
                    ..
                }
            ))
        ));
        let indices: Vec<i64> = plan
            .robot_events
            .iter()
            .filter_map(|(_, e)| match e {
                RobotEvent::Topic { index, .. } => Some(*index),
                _ => None,
            })
            .collect();
        assert_eq!(indices, (1..=indices.len() as i64).collect::<Vec<_>>());
        // Topics last 3 min on average (1.8–4.2 min): 20 minutes hold about 4–11 of them.
        assert!((4..=11).contains(&indices.len()), "{indices:?}");
    }

    #[test]
    fn speech_shares_are_uneven_and_vary_between_sessions() {
        let mut dominant_shares = Vec::new();
        for seed in 0..10 {
            let plan = plan_for(seed, 4, 20.0);
            let spoken: Vec<f64> = plan
                .talk
                .iter()
                .map(|t| t.iter().map(|s| s.end - s.start).sum())
                .collect();
            let total: f64 = spoken.iter().sum();
            let top = spoken.iter().cloned().fold(0.0, f64::max) / total;
            dominant_shares.push(top);
        }
        // A balanced group of four gives the top speaker 25 %; ours should often exceed it
        // clearly and not always by the same amount.
        let above = dominant_shares.iter().filter(|s| **s > 0.35).count();
        assert!(above >= 3, "{dominant_shares:?}");
        let spread = dominant_shares.iter().cloned().fold(0.0, f64::max)
            - dominant_shares.iter().cloned().fold(1.0, f64::min);
        assert!(spread > 0.1, "{dominant_shares:?}");
    }
}
