//! Speech share, unevenness and balance of a topic so far (contract section 4: node 0–1,
//! global 1).

/// Participation measures of every node, from its main-speaker frame counts in the topic.
#[derive(Debug, Clone, PartialEq)]
pub struct Participation {
    /// sp_i = s_i / Σ_j s_j; all 0 if nobody has spoken.
    pub speech_share: Vec<f64>,
    /// uneven^i = sp_i − 1/|P|; all 0 if nobody has spoken.
    pub unevenness: Vec<f64>,
    /// bal^i = 1/|P| − |uneven^i| / max(uneven_g); all 0 if nobody has spoken.
    pub balance: Vec<f64>,
    /// uneven_g = Σ_i |uneven^i|; 0 if nobody has spoken.
    pub group_unevenness: f64,
    /// bal_g = 1 − uneven_g / max(uneven_g); 0 if nobody has spoken.
    pub group_balance: f64,
}

/// The largest possible uneven_g for |P| people: one person holds the whole share, so
/// (1 − 1/|P|) + (|P| − 1)/|P| = 2(|P| − 1)/|P|.
pub fn max_group_unevenness(group_size: usize) -> f64 {
    if group_size == 0 {
        return 0.0;
    }
    let size = group_size as f64;
    2.0 * (size - 1.0) / size
}

/// Participation from `main_speaker_frames[i]` = frames of the topic (up to the decision) in
/// which node i was the main speaker.
pub fn participation(main_speaker_frames: &[u64]) -> Participation {
    let group_size = main_speaker_frames.len();
    let total: u64 = main_speaker_frames.iter().sum();
    if total == 0 {
        return Participation {
            speech_share: vec![0.0; group_size],
            unevenness: vec![0.0; group_size],
            balance: vec![0.0; group_size],
            group_unevenness: 0.0,
            group_balance: 0.0,
        };
    }
    let fair_share = 1.0 / group_size as f64;
    let max_unevenness = max_group_unevenness(group_size);
    // A group of one is always perfectly even; dividing 0 by 0 would say otherwise.
    let relative = |unevenness: f64| {
        if max_unevenness > 0.0 {
            unevenness / max_unevenness
        } else {
            0.0
        }
    };
    let speech_share: Vec<f64> = main_speaker_frames
        .iter()
        .map(|&frames| frames as f64 / total as f64)
        .collect();
    let unevenness: Vec<f64> = speech_share
        .iter()
        .map(|share| share - fair_share)
        .collect();
    let balance = unevenness
        .iter()
        .map(|uneven| fair_share - relative(uneven.abs()))
        .collect();
    let group_unevenness = unevenness.iter().map(|uneven| uneven.abs()).sum();
    Participation {
        speech_share,
        unevenness,
        balance,
        group_unevenness,
        group_balance: 1.0 - relative(group_unevenness),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn nobody_has_spoken_in_the_topic() {
        let result = participation(&[0, 0, 0]);
        assert_eq!(result.speech_share, vec![0.0; 3]);
        assert_eq!(result.unevenness, vec![0.0; 3]);
        assert_eq!(result.balance, vec![0.0; 3]);
        assert_eq!((result.group_unevenness, result.group_balance), (0.0, 0.0));
    }

    #[test]
    fn triad_by_hand() {
        // Frames 6, 3, 1 of 10: sp = 0.6, 0.3, 0.1; uneven = 0.6−1/3, 0.3−1/3, 0.1−1/3
        // = 4/15, −1/30, −7/30; uneven_g = 8/30 + 1/30 + 7/30 = 16/30; max = 2·2/3 = 4/3.
        // bal^0 = 1/3 − (8/30)/(4/3) = 1/3 − 0.2; bal^1 = 1/3 − (1/30)/(4/3) = 1/3 − 0.025;
        // bal^2 = 1/3 − (7/30)/(4/3) = 1/3 − 0.175; bal_g = 1 − (16/30)/(4/3) = 1 − 0.4 = 0.6.
        let result = participation(&[6, 3, 1]);
        let expected_share = [0.6, 0.3, 0.1];
        let expected_uneven = [4.0 / 15.0, -1.0 / 30.0, -7.0 / 30.0];
        let expected_balance = [1.0 / 3.0 - 0.2, 1.0 / 3.0 - 0.025, 1.0 / 3.0 - 0.175];
        for node in 0..3 {
            assert!(close(result.speech_share[node], expected_share[node]));
            assert!(close(result.unevenness[node], expected_uneven[node]));
            assert!(close(result.balance[node], expected_balance[node]));
        }
        assert!(close(result.group_unevenness, 16.0 / 30.0));
        assert!(close(result.group_balance, 0.6));
        // Σ bal^i = 1 − uneven_g/max = bal_g.
        assert!(close(
            result.balance.iter().sum::<f64>(),
            result.group_balance
        ));
    }

    #[test]
    fn dyad_where_one_person_holds_the_floor() {
        // sp = 1, 0; uneven = ±1/2; uneven_g = 1 = max(2·1/2); bal^i = 1/2 − (1/2)/1 = 0; bal_g = 0.
        let result = participation(&[5, 0]);
        assert_eq!(result.speech_share, vec![1.0, 0.0]);
        assert_eq!(result.unevenness, vec![0.5, -0.5]);
        assert_eq!(result.balance, vec![0.0, 0.0]);
        assert_eq!((result.group_unevenness, result.group_balance), (1.0, 0.0));
    }

    #[test]
    fn perfectly_even_dyad() {
        // sp = 1/2 each: uneven 0, bal^i = 1/2, bal_g = 1.
        let result = participation(&[4, 4]);
        assert_eq!(result.balance, vec![0.5, 0.5]);
        assert_eq!(result.group_balance, 1.0);
    }

    #[test]
    fn group_of_one_is_even() {
        let result = participation(&[3]);
        assert_eq!(result.speech_share, vec![1.0]);
        assert_eq!(result.balance, vec![1.0]);
        assert_eq!(result.group_balance, 1.0);
    }
}
