//! Turning the policy's action distribution into one action: greedy or sampled, optionally with
//! a STOP threshold. An imitation-trained policy spreads a few percent of probability on STOP
//! wherever it is unsure, so plain sampling ends most long episodes early and greedy never stops;
//! with a threshold, STOP is taken only when its probability reaches it and otherwise the choice
//! is among the moves. The threshold belongs to the weights (their manifest), so the node and the
//! evaluation decode a policy the same way.

use super::escape::Escape;
use super::goal_memory::GoalMemory;
use super::look_around::LookAround;
use super::ActionSelection;
use crate::model_files::Decoding;
use crate::nn::NUM_ACTIONS;
use zsel_msgs::{Action, GoalModality};

const STOP: usize = Action::Stop as usize;

/// The chosen action id for probabilities `p` (in `Action::ALL` order); `u` in [0, 1) is the
/// sampler's draw and `temperature` the one it draws at (both unused when greedy).
pub fn select_action(
    p: &[f32; NUM_ACTIONS],
    selection: ActionSelection,
    stop_threshold: Option<f32>,
    temperature: f32,
    u: f32,
) -> usize {
    let mut p = *p;
    if let Some(t) = stop_threshold {
        if p[STOP] >= t {
            return STOP;
        }
        p[STOP] = 0.0;
    }
    match selection {
        ActionSelection::Greedy => argmax(&p),
        ActionSelection::Sample { .. } => sample(&sharpen(&p, temperature), u),
    }
}

/// `p` raised to 1/`temperature` (unnormalised; [`sample`] normalises), computed relative to
/// the largest entry so that low temperatures do not underflow to all zeros.
pub fn sharpen(p: &[f32; NUM_ACTIONS], temperature: f32) -> [f32; NUM_ACTIONS] {
    if temperature == 1.0 {
        return *p;
    }
    let top = p.iter().fold(0f32, |m, &x| m.max(x));
    if top <= 0.0 {
        return *p;
    }
    p.map(|x| (x / top).powf(1.0 / temperature))
}

/// The reach probability a STOP decision sees when the head must be sure on `steps` views in a
/// row: the smallest of this step's `p` and the last `steps − 1` of `recent` (oldest first);
/// −∞, which no threshold reaches, until there are that many.
pub fn reach_in_a_row(p: f32, recent: &[f32], steps: u32) -> f32 {
    let need = steps.max(1) as usize - 1;
    if recent.len() < need {
        return f32::NEG_INFINITY;
    }
    recent[recent.len() - need..]
        .iter()
        .fold(p, |m, &q| m.min(q))
}

/// The action taken when a reach head's STOP becomes a few moves first (the head fires a
/// little short of the goal, or beside it). `left` is the episode's approach: None until the
/// head decides STOP, then the moves still to take; `selected` is what the decoding chose this
/// step, and `plan` gives the moves once it first chooses STOP.
pub fn approach_stop(
    selected: Action,
    left: &mut Option<Vec<Action>>,
    plan: impl FnOnce() -> Vec<Action>,
) -> Action {
    match left {
        Some(moves) if moves.is_empty() => Action::Stop,
        Some(moves) => moves.remove(0),
        None if selected == Action::Stop => {
            let mut moves = plan();
            if moves.is_empty() {
                return Action::Stop;
            }
            let first = moves.remove(0);
            *left = Some(moves);
            first
        }
        None => selected,
    }
}

/// 30° turns that make a quarter turn.
const QUARTER_TURN: usize = 3;
/// Where the goal lies this far from the goal pose's side, the last mile stops short of it: the
/// success radius is 1 m and the offset is a coarse guess.
const LAST_MILE_SHORT_M: f32 = 0.4;
/// One MOVE_FORWARD (m).
const FORWARD_M: f32 = 0.25;
/// The most MOVE_FORWARDs a last mile walks.
const LAST_MILE_MAX_FORWARDS: usize = 3;

/// The moves a reach head's STOP becomes: where the goal-offset head puts the goal at least
/// `side` m to one side (`offset` = [metres ahead, metres to the left]), a quarter turn that
/// way and round((|left| − 0.4) / 0.25) MOVE_FORWARDs (1 to 3); otherwise `forward`
/// MOVE_FORWARDs. Chosen on validation paths, where most wrong STOPs lie 0.8–1.2 m beside
/// the goal (runs/README.md, sessions 11–12).
pub fn last_mile_moves(offset: Option<[f32; 2]>, side: Option<f32>, forward: u32) -> Vec<Action> {
    match (offset, side) {
        (Some([_, left]), Some(side)) if left.abs() >= side => {
            let turn = if left > 0.0 {
                Action::TurnLeft
            } else {
                Action::TurnRight
            };
            let walk = (((left.abs() - LAST_MILE_SHORT_M) / FORWARD_M).round() as usize)
                .clamp(1, LAST_MILE_MAX_FORWARDS);
            let mut moves = vec![turn; QUARTER_TURN];
            moves.extend(std::iter::repeat_n(Action::MoveForward, walk));
            moves
        }
        _ => vec![Action::MoveForward; forward as usize],
    }
}

/// Below this distance (m) to where the goal-offset head puts the goal, homing leaves the
/// move to the policy: the guess is coarser than the distance.
const HOMING_NEAR_M: f32 = 0.5;
/// Homing turns when the goal lies more than this (°) off the heading: half a 30° turn.
const HOMING_DEAD_BAND_DEG: f32 = 15.0;

/// The move toward where the goal-offset head puts the goal (`offset` = [metres ahead, metres
/// to the left]) while the reach head is fairly sure the goal is near but not sure enough to
/// STOP: a 30° turn toward it when it lies more than 15° off the heading, else MOVE_FORWARD.
/// None leaves the move to the policy: the goal is nearer than 0.5 m, the last move was a
/// MOVE_FORWARD that did not move (`blocked`: the view did not change), or the turn would undo
/// the last one.
pub fn homing_move(offset: [f32; 2], previous: Option<Action>, blocked: bool) -> Option<Action> {
    let [ahead, left] = offset;
    if ahead.hypot(left) < HOMING_NEAR_M || blocked {
        return None;
    }
    let bearing = left.atan2(ahead).to_degrees();
    let turn = if bearing > HOMING_DEAD_BAND_DEG {
        Action::TurnLeft
    } else if bearing < -HOMING_DEAD_BAND_DEG {
        Action::TurnRight
    } else {
        return Some(Action::MoveForward);
    };
    let undoes = matches!(
        (previous, turn),
        (Some(Action::TurnLeft), Action::TurnRight) | (Some(Action::TurnRight), Action::TurnLeft)
    );
    (!undoes).then_some(turn)
}

/// How a reach head's decisions are carried out for one modality.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeadMoves {
    /// MOVE_FORWARDs a STOP becomes first.
    pub forward: u32,
    /// From how far to one side (m) the goal-offset head turns them into a last mile.
    pub last_mile_side: Option<f32>,
    /// From which reach probability the goal-offset head steers below the STOP threshold.
    pub homing_from: Option<f32>,
    /// After how many steps without one the agent looks around again (`LookAround`; the
    /// first look is at the start).
    pub look_around_every: Option<u32>,
    /// For how many steps after the offset head last put the goal somewhere homing goes on
    /// walking there (`GoalMemory`; None: homing sees only the current view).
    pub goal_memory_steps: Option<u32>,
    /// After how many steps within a metre of one spot the agent walks off toward where it
    /// has been least (`Escape`; None: never).
    pub escape_after: Option<u32>,
    /// From which of the policy's own STOP probabilities the agent STOPs as well as by the
    /// head (`policy_stop_or`; None: the head alone).
    pub policy_stop_from: Option<f32>,
    /// From which gate probability the goal-offset head's guesses count
    /// (`GoalOffsetHead::gated_offsets`; None: all count).
    pub offset_gate_from: Option<f32>,
    /// STOP where homing reaches the goal memory's goal.
    pub stop_at_memory: bool,
}

impl HeadMoves {
    /// No head rule: the head's STOP is taken where it is decided and the policy walks.
    pub const NONE: HeadMoves = HeadMoves {
        forward: 0,
        last_mile_side: None,
        homing_from: None,
        look_around_every: None,
        goal_memory_steps: None,
        escape_after: None,
        policy_stop_from: None,
        offset_gate_from: None,
        stop_at_memory: false,
    };

    /// The rule `decoding` sets for goals of modality `m`; the node and the evaluation both
    /// read it from here, so they carry out a head's decisions alike.
    pub fn from_decoding(decoding: &Decoding, m: GoalModality) -> HeadMoves {
        HeadMoves {
            forward: decoding.reach_forward_for(m),
            last_mile_side: decoding.last_mile_side_for(m),
            homing_from: decoding.homing_from_for(m),
            look_around_every: decoding.look_around_every_for(m),
            goal_memory_steps: decoding.goal_memory_steps_for(m),
            escape_after: decoding.escape_after_for(m),
            policy_stop_from: decoding.policy_stop_from_for(m),
            offset_gate_from: decoding.offset_gate_from_for(m),
            stop_at_memory: decoding.stop_at_memory_for(m),
        }
    }
}

/// What one episode's head rule carries from step to step; a new episode starts from the
/// default.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HeadState {
    /// After the head decided STOP with moves before it: the moves still to take.
    pub approach: Option<Vec<Action>>,
    /// Where the episode is in its looks around.
    pub look: LookAround,
    /// The dead-reckoned pose and where the goal was seen.
    pub memory: GoalMemory,
    /// Where the episode has been, and an escape under way.
    pub escape: Escape,
}

/// The action of an episode whose STOP comes from a reach head: homing, looking around, then
/// the approach a STOP becomes (`approach_stop`, `last_mile_moves`). `chosen` is the
/// decoding's choice, `p_reach` this step's head probability and `last_p` the previous step's,
/// `previous` the last action; `offset` gives where the goal-offset head puts the goal from
/// this view and runs at most once a step, only where a rule needs it. The node and the
/// evaluation share it.
pub fn head_action<E>(
    chosen: Action,
    p_reach: f32,
    last_p: Option<f32>,
    previous: Option<Action>,
    state: &mut HeadState,
    rule: HeadMoves,
    mut offset: impl FnMut() -> Result<Option<[f32; 2]>, E>,
) -> Result<Action, E> {
    let mut chosen = chosen;
    // A forward move that left the view as it was did not move.
    let blocked = previous == Some(Action::MoveForward) && last_p == Some(p_reach);
    if rule.goal_memory_steps.is_some() || rule.escape_after.is_some() {
        state.memory.moved(previous, blocked);
    }
    if state.approach.is_none() && chosen != Action::Stop {
        let mut target = None;
        if rule.homing_from.is_some_and(|f| p_reach >= f) {
            target = offset()?;
            if let (Some(o), Some(_)) = (target, rule.goal_memory_steps) {
                state.memory.saw(o, p_reach);
            }
        }
        if let Some(keep) = rule.goal_memory_steps {
            target = state.memory.offset(keep);
            if target.is_some_and(|[ahead, left]| ahead.hypot(left) < HOMING_NEAR_M) {
                state.memory.forget();
                // Arrived where the guesses put the goal: no approach, no last mile.
                if rule.stop_at_memory {
                    return Ok(Action::Stop);
                }
            }
        }
        // Blocked, the policy decides.
        if let Some(o) = target {
            chosen = homing_move(o, previous, blocked).unwrap_or(chosen);
        }
        if let Some(after) = rule.escape_after {
            let escape = state.escape.step(state.memory.pose(), blocked, after);
            match (target, escape) {
                // Homing has something to walk to.
                (Some(_), _) => state.escape.cancel(),
                (None, Some(a)) => chosen = a,
                (None, None) => {}
            }
        }
        if let Some(every) = rule.look_around_every {
            if state.look.turns_now(every, target.is_some()) {
                chosen = Action::TurnLeft;
            }
        }
    }
    // The offset head runs once an episode for the last mile, when the head first decides STOP.
    let at_stop = match (chosen, &state.approach, rule.last_mile_side) {
        (Action::Stop, None, Some(_)) => offset()?,
        _ => None,
    };
    Ok(approach_stop(chosen, &mut state.approach, || {
        last_mile_moves(at_stop, rule.last_mile_side, rule.forward)
    }))
}

/// `action` (the head rule's, `head_action`), or STOP where the policy's own STOP probability
/// `policy_stop` reaches `rule.policy_stop_from`: a STOP at once, without the approach a head's
/// STOP becomes, since the policy judges arrival from its walk, not from facing the goal view.
pub fn policy_stop_or(action: Action, policy_stop: f32, rule: HeadMoves) -> Action {
    match rule.policy_stop_from {
        Some(from) if policy_stop >= from => Action::Stop,
        _ => action,
    }
}

/// Index of the largest entry (ties → lowest index).
pub fn argmax(p: &[f32]) -> usize {
    (0..p.len()).fold(0, |best, i| if p[i] > p[best] { i } else { best })
}

/// Inverse-CDF draw with `u` in [0, 1) from unnormalised non-negative weights.
pub fn sample(p: &[f32], u: f32) -> usize {
    let total: f32 = p.iter().sum();
    let mut acc = 0.0;
    let mut last = p.len() - 1;
    for (i, &pi) in p.iter().enumerate() {
        if pi > 0.0 {
            last = i;
        }
        acc += pi / total;
        if u < acc {
            return i;
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_approach_walks_its_moves_and_then_stops() {
        let mut left = None;
        let two = || vec![Action::MoveForward; 2];
        assert_eq!(
            approach_stop(Action::TurnLeft, &mut left, two),
            Action::TurnLeft
        );
        assert_eq!(left, None);
        let mut left = None;
        let walked: Vec<Action> = [Action::Stop, Action::TurnLeft, Action::TurnRight]
            .into_iter()
            .map(|a| approach_stop(a, &mut left, two))
            .collect();
        // Once planned, the approach ignores what the decoding chooses and plans no more.
        assert_eq!(
            approach_stop(Action::TurnLeft, &mut left, || panic!("planned twice")),
            Action::Stop
        );
        assert_eq!(
            walked,
            [Action::MoveForward, Action::MoveForward, Action::Stop]
        );
        let mut none = None;
        assert_eq!(
            approach_stop(Action::Stop, &mut none, Vec::new),
            Action::Stop
        );
        assert_eq!(none, None);
    }

    #[test]
    fn the_last_mile_turns_to_the_side_the_goal_is_on_and_walks_its_distance() {
        use Action::{MoveForward as F, TurnLeft as L, TurnRight as R};
        // Without an offset head, or with the goal nearly ahead: the plain steps forward.
        assert_eq!(last_mile_moves(None, Some(0.5), 1), [F]);
        assert_eq!(last_mile_moves(Some([0.5, 0.3]), Some(0.5), 1), [F]);
        assert_eq!(last_mile_moves(Some([0.5, 2.0]), None, 0), []);
        // 1 m to the left: a quarter turn left, then round(0.6 / 0.25) = 2 steps.
        assert_eq!(
            last_mile_moves(Some([0.0, 1.0]), Some(0.5), 1),
            [L, L, L, F, F]
        );
        // Just past the side threshold on the right: at least one step.
        assert_eq!(
            last_mile_moves(Some([0.2, -0.5]), Some(0.5), 1),
            [R, R, R, F]
        );
        // Far: at most three.
        assert_eq!(
            last_mile_moves(Some([0.0, -3.0]), Some(0.5), 0),
            [R, R, R, F, F, F]
        );
    }

    #[test]
    fn homing_turns_toward_the_goal_walks_to_it_and_yields_when_it_cannot() {
        use Action::{MoveForward as F, TurnLeft as L, TurnRight as R};
        // Ahead within half a turn: walk; to the left or right: turn that way.
        assert_eq!(homing_move([1.5, 0.2], None, false), Some(F));
        assert_eq!(homing_move([1.0, 1.0], Some(F), false), Some(L));
        assert_eq!(homing_move([0.3, -1.2], Some(F), false), Some(R));
        // Behind is a turn too.
        assert_eq!(homing_move([-1.0, 0.1], None, false), Some(L));
        // Near, blocked, or undoing the last turn: the policy's move.
        assert_eq!(homing_move([0.3, 0.2], None, false), None);
        assert_eq!(homing_move([1.5, 0.0], Some(F), true), None);
        assert_eq!(homing_move([1.0, 1.0], Some(R), false), None);
        assert_eq!(homing_move([1.0, -1.0], Some(L), false), None);
    }

    #[test]
    fn the_policys_stop_overrides_the_head_rule_only_from_its_threshold() {
        let rule = HeadMoves {
            policy_stop_from: Some(0.6),
            ..HeadMoves::NONE
        };
        let f = Action::MoveForward;
        assert_eq!(policy_stop_or(f, 0.59, rule), f);
        assert_eq!(policy_stop_or(f, 0.6, rule), Action::Stop);
        assert_eq!(policy_stop_or(f, 1.0, HeadMoves::NONE), f);
    }

    #[test]
    fn homing_with_a_goal_memory_walks_on_where_the_goal_was_seen() {
        use Action::{MoveForward as F, TurnRight as R};
        let rule = |keep| HeadMoves {
            forward: 1,
            last_mile_side: Some(0.5),
            homing_from: Some(0.15),
            look_around_every: None,
            goal_memory_steps: keep,
            ..HeadMoves::NONE
        };
        // Seen 2 m ahead once, then out of the head's sight; the policy would turn right.
        let walk = |keep| {
            let mut state = HeadState::default();
            let mut previous = None;
            let mut last_p = None;
            [0.5, 0.1, 0.11, 0.12, 0.13, 0.14]
                .into_iter()
                .map(|p: f32| {
                    let a = head_action(R, p, last_p, previous, &mut state, rule(keep), || {
                        Ok::<_, ()>(Some([2.0, 0.0]))
                    })
                    .unwrap();
                    (previous, last_p) = (Some(a), Some(p));
                    a
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(walk(None), [F, R, R, R, R, R]);
        // Remembered for two steps: two more forward; for ten, forward on every step (the
        // goal is still 1.25 m ahead at the last).
        assert_eq!(walk(Some(2)), [F, F, F, R, R, R]);
        assert_eq!(walk(Some(10)), [F, F, F, F, F, F]);
    }

    #[test]
    fn with_stop_at_memory_the_agent_stops_where_homing_reaches_the_remembered_goal() {
        use Action::{MoveForward as F, Stop as S, TurnRight as R};
        let rule = |stop_at_memory| HeadMoves {
            forward: 1,
            last_mile_side: Some(0.5),
            homing_from: Some(0.15),
            goal_memory_steps: Some(10),
            stop_at_memory,
            ..HeadMoves::NONE
        };
        // Seen 1 m ahead once, then out of sight: three steps forward reach it (0.25 m
        // left: arrived), where the memory is forgotten and the policy turns or it STOPs.
        let walk = |stop_at_memory| {
            let mut state = HeadState::default();
            let (mut previous, mut last_p) = (None, None);
            [0.5, 0.1, 0.11, 0.12]
                .into_iter()
                .map(|p: f32| {
                    let a = head_action(
                        R,
                        p,
                        last_p,
                        previous,
                        &mut state,
                        rule(stop_at_memory),
                        || Ok::<_, ()>(Some([1.0, 0.0])),
                    )
                    .unwrap();
                    (previous, last_p) = (Some(a), Some(p));
                    a
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(walk(false), [F, F, F, R]);
        assert_eq!(walk(true), [F, F, F, S]);
    }

    #[test]
    fn a_policy_spinning_on_the_spot_is_walked_off_unless_homing_has_a_goal() {
        use Action::{MoveForward as F, TurnLeft as L};
        let rule = |homing_from| HeadMoves {
            escape_after: Some(4),
            homing_from,
            last_mile_side: Some(0.5),
            ..HeadMoves::NONE
        };
        // The policy turns left on every step; the head sees nothing (p 0, a new value each
        // step so that no move reads as blocked).
        let walk = |homing_from, goal: Option<[f32; 2]>| {
            let mut state = HeadState::default();
            let mut previous = None;
            (0..8)
                .map(|k| {
                    let p = 0.001 * k as f32;
                    let a =
                        head_action(L, p, None, previous, &mut state, rule(homing_from), || {
                            Ok::<_, ()>(goal)
                        })
                        .unwrap();
                    previous = Some(a);
                    a
                })
                .collect::<Vec<_>>()
        };
        // Four steps of spinning, then the escape walks straight off (nothing is visited yet).
        assert_eq!(walk(None, None), [L, L, L, L, F, F, F, F]);
        // With the goal 2 m ahead for homing, homing walks there and no escape starts.
        assert_eq!(walk(Some(0.0), Some([2.0, 0.0])), [F; 8]);
    }

    #[test]
    fn temperature_sharpens_the_draw_and_one_leaves_it() {
        let p = [0.0, 0.5, 0.3, 0.2];
        assert_eq!(sharpen(&p, 1.0), p);
        let cold = sharpen(&p, 0.5);
        let total: f32 = cold.iter().sum();
        assert!((cold[1] / total - 0.25 / 0.38).abs() < 1e-5, "{cold:?}");
        assert_eq!(cold[0], 0.0);
        // Very cold is greedy for every draw; very warm is near uniform over the moves.
        let draw = ActionSelection::Sample { seed: 0 };
        for u in [0.0, 0.5, 0.999] {
            assert_eq!(select_action(&p, draw, None, 0.01, u), 1);
        }
        let hot = sharpen(&p, 100.0);
        assert!(hot[1..].iter().all(|&x| x > 0.98), "{hot:?}");
        // The moves are sharpened after the threshold has taken STOP out.
        let unsure = [0.4, 0.35, 0.25, 0.0];
        assert_eq!(select_action(&unsure, draw, Some(0.5), 0.05, 0.9), 1);
    }

    #[test]
    fn reach_in_a_row_is_the_smallest_of_the_last_steps() {
        assert_eq!(reach_in_a_row(0.9, &[], 1), 0.9);
        assert_eq!(reach_in_a_row(0.9, &[], 2), f32::NEG_INFINITY);
        assert_eq!(reach_in_a_row(0.9, &[0.2, 0.95], 2), 0.9);
        assert_eq!(reach_in_a_row(0.99, &[0.2, 0.95], 3), 0.2);
        assert_eq!(reach_in_a_row(0.99, &[0.2, 0.95], 2), 0.95);
    }

    #[test]
    fn sample_and_argmax_follow_the_distribution() {
        let p = [0.1, 0.6, 0.2, 0.1];
        assert_eq!(argmax(&p), 1);
        assert_eq!(sample(&p, 0.05), 0);
        assert_eq!(sample(&p, 0.65), 1);
        assert_eq!(sample(&p, 0.75), 2);
        assert_eq!(sample(&p, 0.999), 3);
        // Rounding past the end never lands on a zero-weight action.
        assert_eq!(sample(&[0.3, 0.7, 0.0, 0.0], 1.0), 1);
    }

    #[test]
    fn stop_threshold_gates_stop_and_renormalises_the_moves() {
        let greedy = ActionSelection::Greedy;
        let draw = ActionSelection::Sample { seed: 0 };
        let unsure = [0.4, 0.3, 0.2, 0.1];
        assert_eq!(select_action(&unsure, greedy, None, 1.0, 0.0), STOP);
        assert_eq!(select_action(&unsure, greedy, Some(0.5), 1.0, 0.0), 1);
        assert_eq!(select_action(&unsure, draw, None, 1.0, 0.1), STOP);
        // Without STOP the moves weigh 0.3 : 0.2 : 0.1 → a draw of 0.55 lands on TURN_LEFT.
        assert_eq!(select_action(&unsure, draw, Some(0.5), 1.0, 0.55), 2);
        assert_eq!(select_action(&unsure, draw, Some(0.5), 1.0, 0.0), 1);
        let sure = [0.8, 0.1, 0.05, 0.05];
        assert_eq!(select_action(&sure, draw, Some(0.5), 1.0, 0.99), STOP);
    }
}
