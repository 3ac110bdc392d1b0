//! The metadata of a log: the build's git revision, MuJoCo's version and
//! wall-clock times.

/// The git revision the binary was built from: the `IMSTWIN_GIT_REVISION`
/// variable set at build time (by build.rs: `cargo:rustc-env`), else at run
/// time, else `"unknown"` (a build from a source archive).
pub fn git_revision() -> String {
    option_env!("IMSTWIN_GIT_REVISION")
        .map(str::to_string)
        .or_else(|| std::env::var("IMSTWIN_GIT_REVISION").ok())
        .filter(|s| !s.trim().is_empty())
        .unwrap_or_else(|| "unknown".to_string())
}

/// MuJoCo's integer version (`mj_version()`, e.g. 222) as `2.2.2`.
pub fn mujoco_version_text(version: i32) -> String {
    if version < 100 {
        return version.to_string();
    }
    format!("{}.{}.{}", version / 100, (version / 10) % 10, version % 10)
}

/// Nanoseconds since the Unix epoch of a wall-clock instant, for MCAP
/// attachment `create_time` (0 before 1970).
pub fn unix_ns(t: std::time::SystemTime) -> u64 {
    t.duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos().min(u128::from(u64::MAX)) as u64)
        .unwrap_or(0)
}

/// A wall-clock instant as RFC 3339 UTC with milliseconds,
/// `2026-12-15T17:05:59.123Z` (civil-from-days, no time-zone database).
pub fn utc_rfc3339(t: std::time::SystemTime) -> String {
    let ns = unix_ns(t);
    let secs = (ns / 1_000_000_000) as i64;
    let millis = (ns / 1_000_000) % 1000;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let (h, m, s) = (rem / 3600, (rem / 60) % 60, rem % 60);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{h:02}:{m:02}:{s:02}.{millis:03}Z")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_texts() {
        assert_eq!(mujoco_version_text(222), "2.2.2");
        let t = std::time::UNIX_EPOCH + std::time::Duration::from_millis(1_797_354_359_123);
        assert_eq!(utc_rfc3339(t), "2026-12-15T17:05:59.123Z");
    }
}
