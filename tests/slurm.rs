//! Issue 14 item 5: `scripts/slurm/sweep-array.sh` on a real single-node
//! Slurm (Debian's `slurm-wlm` and `munge`): the test writes a slurm.conf
//! and a munge key into a temporary folder, starts munged, slurmctld and
//! slurmd on localhost, submits a 4-shard array and its dependent merge,
//! and checks the merged sweep against the unsharded one. The daemons are
//! stopped and the folder removed by a guard, also when the test fails.
//!
//! Without the packages the test FAILS and says how to install them (CI
//! installs them in `.ci/run`).

mod common;

use common::{run_cli, scenario};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

fn have(bin: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {bin}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false)
}

/// A single-node cluster in `dir`; dropping it stops every daemon it
/// started (by the pids in their pid files) and removes `dir`.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start() -> Cluster {
        let missing: Vec<&str> = ["munged", "slurmctld", "slurmd", "sbatch", "squeue", "sinfo"]
            .into_iter()
            .filter(|b| !have(b))
            .collect();
        assert!(
            missing.is_empty(),
            "the Slurm test needs Debian's slurm-wlm and munge (missing: {}): \
             apt-get install -y slurm-wlm munge (.ci/run does this)",
            missing.join(", ")
        );
        let dir = std::env::temp_dir().join(format!("imstwin-slurm-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        for sub in ["state", "spool", "munge"] {
            std::fs::create_dir_all(dir.join(sub)).unwrap();
        }
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        let cluster = Cluster {
            conf: dir.join("slurm.conf"),
            dir: dir.clone(),
        };
        // munge: a fresh 1 KiB key, private socket.
        let key = dir.join("munge/munge.key");
        let mut k = vec![0_u8; 1024];
        {
            use std::io::Read;
            std::fs::File::open("/dev/urandom")
                .unwrap()
                .read_exact(&mut k)
                .unwrap();
        }
        std::fs::write(&key, &k).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).unwrap();
        let sock = dir.join("munge/munge.socket");
        let d = |p: &str| dir.join(p).display().to_string();
        let st = Command::new("munged")
            .arg("--force")
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--socket={}", sock.display()))
            .arg(format!("--pid-file={}", d("munge/munged.pid")))
            .arg(format!("--log-file={}", d("munge/munged.log")))
            .arg(format!("--seed-file={}", d("munge/munged.seed")))
            .status()
            .unwrap();
        assert!(st.success(), "munged did not start: {}", cluster.logs());
        let host = String::from_utf8(Command::new("hostname").arg("-s").output().unwrap().stdout)
            .unwrap()
            .trim()
            .to_string();
        // Ports from the pid: two test runs on one machine do not collide.
        let port = 20_000 + (std::process::id() % 20_000) as u16;
        let cpus = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        let conf = format!(
            "ClusterName=imstwin-test\n\
             SlurmctldHost={host}(127.0.0.1)\n\
             SlurmctldPort={port}\n\
             SlurmdPort={}\n\
             SlurmUser=root\nSlurmdUser=root\n\
             AuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\n\
             StateSaveLocation={}\nSlurmdSpoolDir={}\n\
             SlurmctldPidFile={}\nSlurmdPidFile={}\n\
             SlurmctldLogFile={}\nSlurmdLogFile={}\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
             SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\n\
             JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
             MpiDefault=none\nReturnToService=2\nSchedulerType=sched/backfill\n\
             NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
             PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP\n",
            port + 1,
            sock.display(),
            d("state"),
            d("spool"),
            d("slurmctld.pid"),
            d("slurmd.pid"),
            d("slurmctld.log"),
            d("slurmd.log"),
        );
        std::fs::write(&cluster.conf, conf).unwrap();
        let st = Command::new("slurmctld")
            .arg("-i")
            .arg("-f")
            .arg(&cluster.conf)
            .status()
            .unwrap();
        assert!(st.success(), "slurmctld did not start: {}", cluster.logs());
        let st = Command::new("slurmd")
            .arg("-f")
            .arg(&cluster.conf)
            .status()
            .unwrap();
        assert!(st.success(), "slurmd did not start: {}", cluster.logs());
        // Wait for the node to come up idle.
        let t0 = Instant::now();
        loop {
            let o = cluster
                .cmd("sinfo")
                .args(["-h", "-o", "%T"])
                .output()
                .unwrap();
            let state = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if state == "idle" {
                break;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "node not idle after 30 s ({state}): {}",
                cluster.logs()
            );
            std::thread::sleep(Duration::from_millis(300));
        }
        cluster
    }

    /// A Slurm client command talking to this cluster.
    fn cmd(&self, bin: &str) -> Command {
        let mut c = Command::new(bin);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        for f in ["munge/munged.log", "slurmctld.log", "slurmd.log"] {
            let text = std::fs::read_to_string(self.dir.join(f)).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            s += &format!("\n--- {f} (last lines)\n");
            for l in tail.into_iter().rev() {
                s += l;
                s += "\n";
            }
        }
        s
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        for pidfile in ["slurmd.pid", "slurmctld.pid", "munge/munged.pid"] {
            let p = self.dir.join(pidfile);
            if let Some(pid) = std::fs::read_to_string(&p)
                .ok()
                .and_then(|t| t.trim().parse::<i32>().ok())
            {
                // SAFETY: kill(2) on a daemon this test started.
                unsafe { libc_kill(pid, 15) };
                let t0 = Instant::now();
                // SAFETY: signal 0 only checks the process exists.
                while unsafe { libc_kill(pid, 0) } == 0 && t0.elapsed() < Duration::from_secs(10) {
                    std::thread::sleep(Duration::from_millis(100));
                }
                // SAFETY: as above.
                if unsafe { libc_kill(pid, 0) } == 0 {
                    unsafe { libc_kill(pid, 9) };
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn strip(line: &str) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(line).unwrap();
    v["metrics"]["wall_s"] = 0.into();
    v["metrics"]["realtime_factor"] = 0.into();
    v
}

fn summary(p: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    v["wall_s"] = 0.into();
    v
}

#[test]
fn a_4_shard_slurm_array_and_its_merge_equal_the_unsharded_sweep() {
    let cluster = Cluster::start();
    let work = cluster.dir.join("work");
    std::fs::create_dir_all(&work).unwrap();
    let sc = scenario("flat-ground.toml").display().to_string();
    let extra = [
        "--set",
        "duration=0.5",
        "--set",
        "snapshots.times=[]",
        "--set",
        "sweep.payload_kg=[0.0, 300.0]",
        "--set",
        "sweep.noise_scale=[0.5, 2.0]",
    ];
    // The unsharded reference.
    let full = work.join("full.jsonl");
    let full_s = full.display().to_string();
    let mut args = vec![
        "sweep",
        sc.as_str(),
        "--runs",
        "9",
        "--out",
        full_s.as_str(),
    ];
    args.extend(extra);
    let (code, _, err) = run_cli(&args);
    assert_eq!(code, 0, "{err}");

    // The array and the merge through the shipped script.
    let out = work.join("slurm");
    let script = common::root().join("scripts/slurm/sweep-array.sh");
    let o = cluster
        .cmd("bash")
        .arg(&script)
        .args(["--shards", "4", "--imstwin", env!("CARGO_BIN_EXE_imstwin")])
        .args([sc.as_str(), "9"])
        .arg(&out)
        .arg("--")
        .args(extra)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "submit failed: {said}{}{}",
        String::from_utf8_lossy(&o.stderr),
        cluster.logs()
    );
    println!("{said}");
    // Wait for every job to leave the queue (the merge last).
    let t0 = Instant::now();
    loop {
        let q = cluster
            .cmd("squeue")
            .args(["-h", "-o", "%i %T %r"])
            .output()
            .unwrap();
        let q = String::from_utf8_lossy(&q.stdout).trim().to_string();
        if q.is_empty() {
            break;
        }
        assert!(
            !q.contains("DependencyNeverSatisfied"),
            "a shard failed: {q}\n{}",
            std::fs::read_dir(&out)
                .unwrap()
                .filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().ends_with(".log"))
                .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
                .collect::<Vec<_>>()
                .join("\n")
        );
        assert!(
            t0.elapsed() < Duration::from_secs(90),
            "jobs still queued after 90 s: {q}{}",
            cluster.logs()
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    let merge_log = std::fs::read_to_string(out.join("merge.log")).unwrap_or_default();
    let merged = out.join("sweep.jsonl");
    assert!(merged.exists(), "no merged sweep; merge.log: {merge_log}");
    assert!(merge_log.contains("merged 4 shards"), "{merge_log}");
    for k in 1..=4 {
        let part = std::fs::read_to_string(out.join(format!("part-{k}.jsonl"))).unwrap();
        // Shard k of 4 holds runs k-1, k+3, ... of 9.
        let runs: Vec<u64> = part
            .lines()
            .map(|l| strip(l)["run"].as_u64().unwrap())
            .collect();
        let want: Vec<u64> = (0..9).filter(|i| i % 4 == k - 1).collect();
        assert_eq!(runs, want, "shard {k}");
    }
    let lines = |p: &Path| -> Vec<serde_json::Value> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(strip)
            .collect()
    };
    assert_eq!(lines(&merged), lines(&full));
    assert_eq!(
        summary(&out.join("sweep.summary.json")),
        summary(&work.join("full.summary.json"))
    );
}
