//! What the robot says: the utterance options of the authors' brainstorming study (paper,
//! appendix A), drawn the way their robot drew them: every option once, in shuffled order,
//! before the list is reshuffled, so the robot does not repeat itself.

use crate::model::ActionKind;
use crate::rng::Rng;

const OPINION: &[&str] = &[
    "What do you think?",
    "How do you feel about that?",
    "Do you like that idea?",
    "Does that sound good to you?",
    "Do you agree with that?",
    "Does that make sense to you?",
    "What's your take on this?",
    "Do you feel the same way?",
    "Do you have the same opinion?",
    "What's your opinion on this?",
    "Do you think this is a good idea?",
    "Do you feel this is a good idea?",
    "How do you like this?",
];

const IDEAS: &[&str] = &[
    "Do you have other ideas to share?",
    "Can you think of something more?",
    "Could you share something more that excites you when thinking about this question?",
    "Is there any other point you would like to make?",
    "Anything else you can think of?",
    "Do you have a different idea?",
    "Do you have something else on your mind?",
    "Anything else that comes to your mind?",
    "Any other point that comes to your mind?",
];

const CONCERNS: &[&str] = &[
    "Is there anything that you would recommend to avoid?",
    "Do you feel there could be problems with that?",
    "Do you think there could be any issues with that?",
    "I wonder if there are any cases where this is unsuitable. What do you think?",
    "Is there anything that someone could find concerning?",
];

/// Topic questions of the brainstorming task ("robots in home environments").
pub const TOPIC_QUESTIONS: &[&str] = &[
    "How could a robot help you in the kitchen?",
    "What should a robot never do in your home?",
    "How could a robot support older people living alone?",
    "Would you let a robot look after your children or pets? Why?",
    "What would a robot need to know about you to be useful at home?",
    "How should a home robot behave when guests are visiting?",
    "Which household chores would you hand over to a robot first?",
    "How could a robot help a family plan their week?",
    "What would make you trust a robot in your home?",
    "Where in your home should a robot not be allowed to go?",
    "How should a robot tell you that it made a mistake?",
    "What could a robot do to make your mornings easier?",
];

/// A shuffle bag: each option once, in random order, then again reshuffled.
#[derive(Debug, Clone)]
struct Bag {
    options: &'static [&'static str],
    order: Vec<usize>,
}

impl Bag {
    fn new(options: &'static [&'static str]) -> Self {
        Bag {
            options,
            order: Vec::new(),
        }
    }

    fn draw(&mut self, rng: &mut Rng) -> String {
        if self.order.is_empty() {
            self.order = (0..self.options.len()).collect();
            // Fisher–Yates; the bag is used from the back.
            for i in (1..self.order.len()).rev() {
                let j = rng.below(i + 1);
                self.order.swap(i, j);
            }
        }
        let index = self.order.pop().unwrap_or(0);
        self.options
            .get(index)
            .copied()
            .unwrap_or_default()
            .to_string()
    }
}

/// The robot's utterance options, one bag per action kind.
#[derive(Debug, Clone)]
pub struct Utterances {
    opinion: Bag,
    ideas: Bag,
    concerns: Bag,
    topics: Bag,
}

impl Utterances {
    /// Fresh bags; the topic order is drawn now so every session asks its topics in its own order.
    pub fn new(rng: &mut Rng) -> Self {
        let mut topics = Bag::new(TOPIC_QUESTIONS);
        topics.order = (0..TOPIC_QUESTIONS.len()).collect();
        for i in (1..topics.order.len()).rev() {
            let j = rng.below(i + 1);
            topics.order.swap(i, j);
        }
        Utterances {
            opinion: Bag::new(OPINION),
            ideas: Bag::new(IDEAS),
            concerns: Bag::new(CONCERNS),
            topics,
        }
    }

    /// A question for a speaking action (`opinion`, `ideas`, `concerns`); other kinds say nothing.
    pub fn question(&mut self, what: ActionKind, rng: &mut Rng) -> String {
        match what {
            ActionKind::Opinion => self.opinion.draw(rng),
            ActionKind::Ideas => self.ideas.draw(rng),
            ActionKind::Concerns => self.concerns.draw(rng),
            ActionKind::Topic => self.topics.draw(rng),
            ActionKind::Look => String::new(),
        }
    }

    pub fn topic_question(&mut self, rng: &mut Rng) -> String {
        self.topics.draw(rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bag_gives_every_option_once_before_repeating() {
        let mut rng = Rng::new(5);
        let mut utterances = Utterances::new(&mut rng);
        let mut first_round: Vec<String> = (0..CONCERNS.len())
            .map(|_| utterances.question(ActionKind::Concerns, &mut rng))
            .collect();
        first_round.sort();
        let mut expected: Vec<String> = CONCERNS.iter().map(|s| s.to_string()).collect();
        expected.sort();
        assert_eq!(first_round, expected);
    }
}
