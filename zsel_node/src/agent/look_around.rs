//! Looking around: a full turn on the spot at the start of an episode, and again after every
//! so many steps, so that the reach head sees every heading and homing can take over where it
//! sees something of the goal. The policy's walk is what makes ImageNav's paths long
//! (runs/README.md, session 12); turns cost steps of the budget but no path length, which is
//! what SPL counts.

/// 30° turns that show the eleven headings not yet seen.
pub const LOOK_TURNS: u32 = 11;

/// One episode's look-around: how far into a look it is, and how long since the last one.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LookAround {
    /// Turns still to make in the look under way (0: none is).
    turns_left: u32,
    /// Steps since the last look ended (None: the episode has not looked yet).
    since: Option<u32>,
}

impl LookAround {
    /// Whether this step is one of a look's turns (TURN_LEFT), for looks at the start and
    /// after every `every` steps without one. `homing`: the head is sure enough to steer, which
    /// ends a look (or stands for the first one) since there is something to walk to.
    pub fn turns_now(&mut self, every: u32, homing: bool) -> bool {
        if homing {
            self.since = match (self.turns_left, self.since) {
                (0, Some(s)) => Some(s + 1),
                _ => Some(0),
            };
            self.turns_left = 0;
            return false;
        }
        if self.turns_left == 0 {
            match self.since {
                Some(s) if s < every => {
                    self.since = Some(s + 1);
                    return false;
                }
                _ => self.turns_left = LOOK_TURNS,
            }
        }
        self.turns_left -= 1;
        if self.turns_left == 0 {
            self.since = Some(0);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Which of `n` steps turn, with `homing` on the steps it lists.
    fn turns(every: u32, n: usize, homing: &[usize]) -> Vec<bool> {
        let mut look = LookAround::default();
        (0..n)
            .map(|t| look.turns_now(every, homing.contains(&t)))
            .collect()
    }

    #[test]
    fn a_look_is_eleven_turns_at_the_start_and_again_after_every_steps() {
        let t = turns(3, 30, &[]);
        let expected: Vec<bool> = (0..30)
            .map(|s| s < 11 || (14..25).contains(&s) || s >= 28)
            .collect();
        assert_eq!(t, expected);
    }

    #[test]
    fn homing_ends_a_look_and_counts_as_the_first() {
        // Homing on the first step: no look until `every` steps later.
        let t = turns(4, 8, &[0]);
        assert_eq!(t, [false, false, false, false, false, true, true, true]);
        // Homing in the middle of a look ends it; the count starts again from there.
        let mut look = LookAround::default();
        assert!(look.turns_now(2, false));
        assert!(look.turns_left > 0);
        assert!(!look.turns_now(2, true));
        assert_eq!(look.turns_left, 0);
        assert!(!look.turns_now(2, false));
        assert!(!look.turns_now(2, false));
        assert!(look.turns_now(2, false));
    }
}
