//! The wall clock that trials, fits and workers are stamped with: one helper, so the store
//! and the runner read it the same way.

use std::time::{SystemTime, UNIX_EPOCH};

/// Seconds since the Unix epoch, now.
pub fn unix_now() -> f64 {
    unix_seconds(SystemTime::now())
}

/// Seconds since the Unix epoch of `t`. A time before the epoch (a clock set wrong) is
/// stamped 0 with a warning in the log: a trial's timing informs the report, and is never a
/// reason to stop a study.
pub fn unix_seconds(t: SystemTime) -> f64 {
    match t.duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_secs_f64(),
        Err(e) => {
            log::warn!("the system clock reads {:?} before 1970; stamping time 0", e.duration());
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn times_are_seconds_since_the_epoch_and_a_clock_before_it_reads_zero() {
        assert_eq!(unix_seconds(UNIX_EPOCH + Duration::from_millis(2500)), 2.5);
        assert_eq!(unix_seconds(UNIX_EPOCH - Duration::from_secs(1)), 0.0);
        assert!(unix_now() > 1.7e9, "after 2023");
    }
}
