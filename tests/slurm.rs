//! `volley sweep` under a real Slurm: a single-node cluster on localhost
//! (Debian's `slurm-wlm` and `munge`: `munged`, `slurmctld` and `slurmd`
//! started here, as root, with a generated `slurm.conf`, munge key and
//! state in a temporary folder; `ProctrackType=proctrack/pgid`,
//! `TaskPlugin=task/none`).
//!
//! 1. A 4-task sweep submitted by `scripts/slurm-sweep.sh` as a 2-task
//!    array and the dependent merge: the merged CSV equals a one-process
//!    run's (the timing column aside).
//! 2. One shard cancelled (`scancel`) mid-run, then only that shard
//!    resubmitted: only the missing task runs (the others' `task.json`
//!    stay byte for byte), and the merge that follows is complete.
//!
//! Where Slurm cannot start the test skips and says so, unless
//! `VOLLEY_REQUIRE_SLURM=1` (CI), where it fails. The daemons it started
//! are stopped by their process ids.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A free TCP port on localhost (bound, then released).
fn free_port() -> Result<u16, String> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("no free port: {e}"))
}

/// Polls `ok` every 100 ms until it holds or `limit` passes.
fn wait_for(limit: Duration, mut ok: impl FnMut() -> bool) -> bool {
    let t = Instant::now();
    while t.elapsed() < limit {
        if ok() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    ok()
}

/// The single-node cluster; dropping it cancels its jobs and stops the
/// daemons it started, by their pids.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
    daemons: Vec<(&'static str, Child)>,
}

impl Cluster {
    /// A Slurm command of this cluster.
    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    fn run(&self, program: &str, args: &[&str]) -> Output {
        self.command(program)
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("cannot run {program}: {e}"))
    }

    /// The jobs of `ids` still queued or running.
    fn queued(&self, ids: &[&str]) -> String {
        let out = self.run("squeue", &["-h", "-o", "%i %T", "-j", &ids.join(",")]);
        text(&out.stdout).trim().to_owned()
    }

    /// Waits until none of `ids` is queued or running.
    fn wait_jobs(&self, ids: &[&str], limit: Duration) {
        let ok = wait_for(limit, || self.queued(ids).is_empty());
        assert!(
            ok,
            "jobs {ids:?} still queued after {limit:?}: {}\n{}",
            self.queued(ids),
            self.logs()
        );
    }

    /// The ends of the daemons' logs, for a failure's message.
    fn logs(&self) -> String {
        let mut out = String::new();
        for name in ["slurmctld.log", "slurmd.log", "munged.log"] {
            let t = std::fs::read_to_string(self.dir.join(name)).unwrap_or_default();
            let lines: Vec<&str> = t.lines().collect();
            let tail = lines[lines.len().saturating_sub(15)..].join("\n");
            out.push_str(&format!("--- {name}\n{tail}\n"));
        }
        out
    }

    /// Starts munged, slurmctld and slurmd in `dir`.
    fn start(dir: &Path) -> Result<Cluster, String> {
        for program in [
            "munged",
            "slurmctld",
            "slurmd",
            "sbatch",
            "squeue",
            "scancel",
            "sinfo",
        ] {
            let found = Command::new("sh")
                .args([
                    "-c",
                    &format!("command -v {program} || test -x /usr/sbin/{program}"),
                ])
                .stdout(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if !found {
                return Err(format!(
                    "{program} is not installed (Debian: slurm-wlm, munge)"
                ));
            }
        }
        let uid = Command::new("id")
            .arg("-u")
            .output()
            .map(|o| text(&o.stdout).trim().to_owned())
            .unwrap_or_default();
        if uid != "0" {
            return Err(format!("the daemons need root (uid {uid})"));
        }
        let _ = std::fs::remove_dir_all(dir);
        for sub in ["state", "spool"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| format!("{e}"))?;
        }
        let mut cluster = Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf"),
            daemons: Vec::new(),
        };
        // The munge key: 1 KiB of random bytes, readable by root alone.
        let key = dir.join("munge.key");
        let mut bytes = vec![0u8; 1024];
        {
            use std::io::Read as _;
            std::fs::File::open("/dev/urandom")
                .and_then(|mut f| f.read_exact(&mut bytes))
                .map_err(|e| format!("/dev/urandom: {e}"))?;
        }
        std::fs::write(&key, &bytes).map_err(|e| format!("{e}"))?;
        {
            use std::os::unix::fs::PermissionsExt as _;
            std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600))
                .map_err(|e| format!("{e}"))?;
        }
        let socket = dir.join("munge.sock");
        let d = |name: &str| dir.join(name).display().to_string();
        cluster.spawn(
            "munged",
            Command::new("munged").args([
                "-F".to_owned(),
                "--force".to_owned(),
                format!("--key-file={}", d("munge.key")),
                format!("--socket={}", socket.display()),
                format!("--pid-file={}", d("munged.pid")),
                format!("--log-file={}", d("munged.log")),
                format!("--seed-file={}", d("munged.seed")),
            ]),
        )?;
        if !wait_for(Duration::from_secs(10), || socket.exists()) {
            return Err(format!("munged did not start\n{}", cluster.logs()));
        }
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let (ctld_port, slurmd_port) = (free_port()?, free_port()?);
        let conf = format!(
            "ClusterName=volleytest\n\
             SlurmctldHost=localhost\n\
             SlurmUser=root\n\
             SlurmdUser=root\n\
             SlurmctldPort={ctld_port}\n\
             SlurmdPort={slurmd_port}\n\
             AuthType=auth/munge\n\
             CredType=cred/munge\n\
             AuthInfo=socket={sock}\n\
             StateSaveLocation={state}\n\
             SlurmdSpoolDir={spool}\n\
             SlurmctldPidFile={ctld_pid}\n\
             SlurmdPidFile={slurmd_pid}\n\
             SlurmctldLogFile={ctld_log}\n\
             SlurmdLogFile={slurmd_log}\n\
             ProctrackType=proctrack/pgid\n\
             TaskPlugin=task/none\n\
             JobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\n\
             SchedulerType=sched/builtin\n\
             SelectType=select/cons_tres\n\
             SelectTypeParameters=CR_CPU\n\
             MpiDefault=none\n\
             ReturnToService=2\n\
             NodeName=localhost NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
             PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n",
            sock = socket.display(),
            state = d("state"),
            spool = d("spool"),
            ctld_pid = d("slurmctld.pid"),
            slurmd_pid = d("slurmd.pid"),
            ctld_log = d("slurmctld.log"),
            slurmd_log = d("slurmd.log"),
        );
        std::fs::write(&cluster.conf, conf).map_err(|e| format!("{e}"))?;
        let conf_path = cluster.conf.display().to_string();
        let mut ctld = cluster.command("slurmctld");
        ctld.args(["-D", "-c", "-f", &conf_path]);
        cluster.spawn("slurmctld", &mut ctld)?;
        let mut slurmd = cluster.command("slurmd");
        slurmd.args(["-D", "-N", "localhost", "-f", &conf_path]);
        cluster.spawn("slurmd", &mut slurmd)?;
        let idle = wait_for(Duration::from_secs(30), || {
            let out = cluster.run("sinfo", &["-h", "-o", "%t"]);
            text(&out.stdout).trim() == "idle"
        });
        if !idle {
            return Err(format!("the node did not come up\n{}", cluster.logs()));
        }
        Ok(cluster)
    }

    fn spawn(&mut self, name: &'static str, cmd: &mut Command) -> Result<(), String> {
        let out = std::fs::File::create(self.dir.join(format!("{name}.out")))
            .map_err(|e| format!("{e}"))?;
        let err = out.try_clone().map_err(|e| format!("{e}"))?;
        let child = cmd
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .map_err(|e| format!("cannot start {name}: {e}"))?;
        self.daemons.push((name, child));
        Ok(())
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if !self.daemons.is_empty() {
            // This private cluster's jobs only (its own SLURM_CONF).
            let _ = self
                .command("scancel")
                .args(["--user=root"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status();
        }
        // Stop the daemons by their pids: slurmd, slurmctld, then munged.
        while let Some((_, mut child)) = self.daemons.pop() {
            let pid = child.id().to_string();
            let _ = Command::new("kill").args(["-TERM", &pid]).status();
            let t = Instant::now();
            loop {
                match child.try_wait() {
                    Ok(Some(_)) => break,
                    _ if t.elapsed() > Duration::from_secs(10) => {
                        let _ = child.kill();
                        let _ = child.wait();
                        break;
                    }
                    _ => std::thread::sleep(Duration::from_millis(50)),
                }
            }
        }
    }
}

/// sweep.csv's lines without the `seconds` column.
fn csv_without_seconds(dir: &Path) -> Vec<String> {
    let csv = std::fs::read_to_string(dir.join("sweep.csv"))
        .unwrap_or_else(|e| panic!("{}/sweep.csv: {e}", dir.display()));
    csv.lines()
        .map(|l| l.rsplit_once(',').map_or(l, |(head, _)| head).to_owned())
        .collect()
}

/// Submits with scripts/slurm-sweep.sh; returns (array job, merge job).
fn submit(cluster: &Cluster, manifest: &Path, out: &Path, extra: &[&str]) -> (String, String) {
    let o = cluster
        .command("bash")
        .arg(repo().join("scripts/slurm-sweep.sh"))
        .arg(manifest)
        .arg(out)
        .arg("2")
        .args(extra)
        .env("VOLLEY", env!("CARGO_BIN_EXE_volley"))
        .output()
        .expect("run scripts/slurm-sweep.sh");
    let stdout = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}{}", text(&o.stderr));
    // "array job 12 (shards 0-1 of 2), merge job 13"
    let words: Vec<&str> = stdout.split_whitespace().collect();
    let array = words.get(2).expect("array job id").to_string();
    let merge = words.last().expect("merge job id").to_string();
    (array, merge)
}

fn task_json(out: &Path, key: &str) -> Option<Vec<u8>> {
    std::fs::read(out.join("tasks").join(key).join("task.json")).ok()
}

#[test]
fn a_slurm_array_sweeps_resumes_and_merges() {
    let started = Instant::now();
    let root = std::env::temp_dir().join(format!("volley-slurm-{}", std::process::id()));
    let cluster = match Cluster::start(&root.join("cluster")) {
        Ok(c) => c,
        Err(why) => {
            if std::env::var("VOLLEY_REQUIRE_SLURM").is_ok_and(|v| v == "1") {
                panic!("VOLLEY_REQUIRE_SLURM=1 but Slurm cannot start: {why}");
            }
            eprintln!("skipped: Slurm cannot start here ({why}); set VOLLEY_REQUIRE_SLURM=1 to fail instead");
            return;
        }
    };
    eprintln!("slurm up in {:.1} s", started.elapsed().as_secs_f64());
    let manifest = root.join("tiny.toml");
    let scenario = repo().join("scenarios/paper-single-ball.toml");
    std::fs::write(
        &manifest,
        format!(
            "name = \"tiny\"\nscenarios = [{:?}]\n[grid]\n\"robustness.trials\" = [2]\n\
             \"plan.time_limit\" = [30]\n\"robustness.seed\" = [1, 2, 3, 4]\n",
            scenario.display().to_string()
        ),
    )
    .expect("write manifest");
    let keys: Vec<String> = (1..=4)
        .map(|s| {
            format!(
                "paper-single-ball__robustness.trials=2__plan.time_limit=30__robustness.seed={s}"
            )
        })
        .collect();

    // The reference: one process.
    let one = root.join("one");
    for args in [
        vec![
            "sweep".to_owned(),
            manifest.display().to_string(),
            "--out".into(),
            one.display().to_string(),
        ],
        vec![
            "sweep".to_owned(),
            "--merge".into(),
            one.display().to_string(),
        ],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_volley"))
            .args(&args)
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("JOB_COMPLETION_INDEX")
            .output()
            .expect("run volley");
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    }
    let reference = csv_without_seconds(&one);
    assert_eq!(reference.len(), 5);

    // 1. A 2-task array and the dependent merge.
    let out = root.join("array");
    let (array, merge) = submit(&cluster, &manifest, &out, &[]);
    cluster.wait_jobs(&[&array, &merge], Duration::from_secs(180));
    assert_eq!(
        csv_without_seconds(&out),
        reference,
        "the merge job's sweep.csv\n{}",
        cluster.logs()
    );
    for k in &keys {
        let doc = text(&task_json(&out, k).expect("task.json"));
        assert!(doc.contains("\"shard\":\""), "{doc}");
    }
    eprintln!(
        "array and merge done at {:.1} s",
        started.elapsed().as_secs_f64()
    );

    // 2. Shard 1 (tasks 1 and 3, one at a time) cancelled after its first task.
    let out = root.join("killed");
    let (array, merge) = submit(&cluster, &manifest, &out, &["--cpus-per-task=1"]);
    let first_done = wait_for(Duration::from_secs(120), || {
        task_json(&out, &keys[1]).is_some()
    });
    assert!(first_done, "task 1 never finished\n{}", cluster.logs());
    let o = cluster.run("scancel", &[&format!("{array}_1")]);
    assert!(o.status.success(), "scancel: {}", text(&o.stderr));
    cluster.wait_jobs(&[&array, &merge], Duration::from_secs(120));
    assert!(
        task_json(&out, &keys[3]).is_none(),
        "task 3 finished before its shard was cancelled"
    );
    assert!(
        !out.join("sweep.csv").exists(),
        "the merge ran although a shard failed"
    );
    let before: Vec<Option<Vec<u8>>> = keys[..3].iter().map(|k| task_json(&out, k)).collect();
    assert!(before.iter().all(Option::is_some), "tasks 0-2 done");
    let merged = Command::new(env!("CARGO_BIN_EXE_volley"))
        .args(["sweep", "--merge"])
        .arg(&out)
        .output()
        .expect("run volley");
    let stderr = text(&merged.stderr);
    assert_eq!(merged.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&format!("\n  3 {}\n", keys[3])), "{stderr}");
    assert!(
        stderr.contains("their shards of 2 (--array, with --shard-count 2): 1\n"),
        "{stderr}"
    );
    // Resubmit shard 1 alone: only task 3 runs.
    let (array, merge) = submit(
        &cluster,
        &manifest,
        &out,
        &["--array=1", "--cpus-per-task=1"],
    );
    cluster.wait_jobs(&[&array, &merge], Duration::from_secs(120));
    let after: Vec<Option<Vec<u8>>> = keys[..3].iter().map(|k| task_json(&out, k)).collect();
    assert_eq!(before, after, "a finished task ran again");
    assert!(task_json(&out, &keys[3]).is_some(), "task 3 did not run");
    let log = std::fs::read_to_string(out.join("slurm").join(format!("shard-{array}_1.out")))
        .expect("the resubmitted shard's log");
    assert!(
        log.contains("sweep tiny shard 1/2: 2 tasks: 1 ran, 1 done before, 0 could not run"),
        "{log}"
    );
    assert_eq!(csv_without_seconds(&out), reference, "the second merge");
    drop(cluster);
    eprintln!("slurm test: {:.1} s", started.elapsed().as_secs_f64());
    let _ = std::fs::remove_dir_all(&root);
}
