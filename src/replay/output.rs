//! What `replay` writes: the fit table, `fit.json`, overlay plots
//! (measured against simulated, one PNG per joint and one for the supply)
//! and one MCAP holding the twin's whole replay (every channel of a run)
//! plus `/replay/<signal>` channels with the measured and simulated values
//! side by side, so that Foxglove plots both.

use super::drive::Replayer;
use super::fit::{Pairs, SignalFit};
use crate::error::{Error, Result};
use crate::log::foxglove::documented_object_schema;
use crate::log::foxglove::FieldDoc;
use crate::log::plot::{stacked_line_plots, Panel, Series};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// The fit of one replay, as `fit.json` holds it.
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    pub log: String,
    pub map: String,
    pub scenario: String,
    pub overrides: Vec<String>,
    pub controller: String,
    /// Log rows replayed, their span [s] and the compared window's start [s].
    pub rows: usize,
    pub span_s: f64,
    pub from_s: f64,
    pub signals: Vec<SignalFit>,
    /// The simulation stopped before the log's end (the signals are
    /// compared up to there and marked incomplete).
    pub failure: Option<String>,
    pub notes: Vec<String>,
}

/// The fit table, one line per signal.
pub fn table(r: &FitReport) -> String {
    let mut s = format!(
        "replay of {} ({} rows, {:.3} s) on {} with {}\n",
        r.log, r.rows, r.span_s, r.scenario, r.controller
    );
    s += "signal              unit      n      RMSE     NRMSE        R2      bias  worst error  at [s]   noise  RMSE/noise\n";
    for f in &r.signals {
        s += &format!(
            "{:<18} {:<4} {:>6} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>12.4} {:>7.3} {:>7.4}{} {:>10.2}\n",
            f.signal,
            f.unit,
            f.n,
            f.rmse,
            f.nrmse,
            f.r2,
            f.bias,
            f.max_abs_error,
            f.max_error_at_s,
            f.noise,
            if f.noise_estimated { "*" } else { " " },
            f.rmse_over_noise
        );
    }
    if r.signals.iter().any(|f| f.noise_estimated) {
        s += "* noise estimated from the log (second differences); give `noise` in the map to state it\n";
    }
    for n in &r.notes {
        s += &format!("note: {n}\n");
    }
    if let Some(f) = &r.failure {
        s += &format!("FAILED: the twin stopped early: {f}\n");
    }
    s
}

/// The same as markdown (the `fit.md` file).
pub fn markdown(r: &FitReport) -> String {
    let mut s = format!(
        "# Replay of `{}`\n\n{} rows, {:.3} s, scenario `{}` with `{}`; fitted from t = {} s.\n\n",
        r.log, r.rows, r.span_s, r.scenario, r.controller, r.from_s
    );
    s += "| signal | unit | n | RMSE | NRMSE | R² | bias | worst error | at [s] | noise | RMSE / noise |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
    for f in &r.signals {
        s += &format!(
            "| {} | {} | {} | {:.4} | {:.4} | {:.4} | {:.4} | {:.4} | {:.3} | {:.4}{} | {:.2} |\n",
            f.signal,
            f.unit,
            f.n,
            f.rmse,
            f.nrmse,
            f.r2,
            f.bias,
            f.max_abs_error,
            f.max_error_at_s,
            f.noise,
            if f.noise_estimated { " (est.)" } else { "" },
            f.rmse_over_noise
        );
    }
    for n in &r.notes {
        s += &format!("\nNote: {n}\n");
    }
    s
}

/// Overlay plots: one PNG per joint (its position and pressures, measured
/// against simulated) and one for the supply, in `dir`; returns the files.
pub fn plots(dir: &Path, rep: &Replayer, pairs: &[Pairs], prefix: &str) -> Result<Vec<PathBuf>> {
    let mut groups: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (k, c) in rep.compared.iter().enumerate() {
        let g = c
            .signal
            .name
            .split('.')
            .next()
            .unwrap_or("signal")
            .to_string();
        groups.entry(g).or_default().push(k);
    }
    let mut files = Vec::new();
    for (g, idx) in groups {
        let conv: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> = idx
            .iter()
            .map(|&k| {
                let q = rep.compared[k].signal.quantity();
                let p = &pairs[k];
                let t: Vec<f64> = p.t.iter().map(|t| t + rep.log.t0_log_s).collect();
                (
                    t,
                    p.measured.iter().map(|&v| q.to_report(v)).collect(),
                    p.simulated.iter().map(|&v| q.to_report(v)).collect(),
                )
            })
            .collect();
        let titles: Vec<String> = idx
            .iter()
            .map(|&k| rep.compared[k].signal.name.clone())
            .collect();
        let units: Vec<String> = idx
            .iter()
            .map(|&k| {
                let q = rep.compared[k].signal.quantity();
                format!("[{}]", q.report_unit())
            })
            .collect();
        let panels: Vec<Panel> = conv
            .iter()
            .enumerate()
            .map(|(i, (t, m, s))| Panel {
                title: &titles[i],
                y_label: &units[i],
                series: vec![
                    Series {
                        name: "measured",
                        xs: t,
                        ys: m,
                        dashed: false,
                    },
                    Series {
                        name: "simulated",
                        xs: t,
                        ys: s,
                        dashed: true,
                    },
                ],
            })
            .collect();
        let path = dir.join(format!("{prefix}{g}.png"));
        let h = (260 * panels.len() as u32).max(400);
        stacked_line_plots(
            &path,
            &format!("{g}: measured and simulated"),
            &panels,
            (1200, h),
        )
        .map_err(|e| Error::output(&path, e))?;
        files.push(path);
    }
    Ok(files)
}

/// A `/replay/<signal>` message.
#[derive(Serialize)]
struct ReplayMsg {
    t_s: f64,
    #[serde(flatten)]
    values: BTreeMap<String, f64>,
}

/// Write `dest`: every record of the twin's MCAP at `twin_mcap` (then
/// removed) and the `/replay/<signal>` channels of `pairs`, plus a
/// metadata record `imstwin_replay` and `fit.json` attached.
pub fn combined_mcap(
    dest: &Path,
    twin_mcap: &Path,
    rep: &Replayer,
    pairs: &[Pairs],
    report: &FitReport,
    extra_metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let bytes = std::fs::read(twin_mcap).map_err(|e| Error::output(twin_mcap, e))?;
    let mut file = crate::output::AtomicFile::create(dest)?;
    let partial = file.partial().to_path_buf();
    let merr = |e: mcap::McapError| Error::output(&partial, e);
    {
        let sink = BufWriter::new(
            file.file()
                .try_clone()
                .map_err(|e| Error::output(&partial, e))?,
        );
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(1)
            .library(concat!("imstwin/", env!("CARGO_PKG_VERSION")))
            .create(sink)
            .map_err(merr)?;
        let mut schemas = std::collections::BTreeSet::new();
        let mut max_channel = 0u16;
        let reader =
            mcap::read::ChunkFlattener::new(&bytes).map_err(|e| Error::output(twin_mcap, e))?;
        for record in reader {
            let record = record.map_err(|e| Error::output(twin_mcap, e))?;
            use mcap::records::Record;
            match record {
                Record::Schema { header, data } if !schemas.contains(&header.id) => {
                    schemas.insert(header.id);
                    w.add_schema_with_id(header.id, &header.name, &header.encoding, &data)
                        .map_err(merr)?;
                }
                Record::Channel(c) => {
                    max_channel = max_channel.max(c.id);
                    w.add_channel_with_id(
                        c.id,
                        c.schema_id,
                        &c.topic,
                        &c.message_encoding,
                        &c.metadata,
                    )
                    .map_err(merr)?;
                }
                Record::Message { header, data } => {
                    w.write_to_known_channel(&header, &data).map_err(merr)?
                }
                Record::Attachment { header, data, .. } => w
                    .attach(&mcap::Attachment {
                        log_time: header.log_time,
                        create_time: header.create_time,
                        name: header.name,
                        media_type: header.media_type,
                        data,
                    })
                    .map_err(merr)?,
                Record::Metadata(m) => w.write_metadata(&m).map_err(merr)?,
                _ => {}
            }
        }
        w.write_metadata(&mcap::records::Metadata {
            name: "imstwin_replay".into(),
            metadata: extra_metadata.clone(),
        })
        .map_err(merr)?;
        for (k, c) in rep.compared.iter().enumerate() {
            let q = c.signal.quantity();
            let unit = match q.report_unit() {
                "1" => String::new(),
                u => format!("_{}", u.to_lowercase()),
            };
            let fields = [
                format!("measured{unit}"),
                format!("simulated{unit}"),
                format!("error{unit}"),
            ];
            let docs: Vec<FieldDoc> = vec![
                FieldDoc {
                    name: "t_s",
                    description: "time of the log's row, from its first replayed row [s]",
                },
                FieldDoc {
                    name: &fields[0],
                    description: "the log's value (its column, in the report unit)",
                },
                FieldDoc {
                    name: &fields[1],
                    description: "the twin's value at the row's time minus the sensor latency",
                },
                FieldDoc {
                    name: &fields[2],
                    description: "simulated - measured",
                },
            ];
            let schema = documented_object_schema(
                "imstwin.ReplaySignal",
                &format!(
                    "{}: the log's column {:?} and the replaying twin",
                    c.signal.name, c.signal.spec.column.column
                ),
                &docs,
            );
            let sid = w
                .add_schema("imstwin.ReplaySignal", "jsonschema", schema.as_bytes())
                .map_err(merr)?;
            max_channel += 1;
            let topic = format!("/replay/{}", c.signal.name.replace('.', "/"));
            let ch = w
                .add_channel_with_id(max_channel, sid, &topic, "json", &BTreeMap::new())
                .map_err(merr)?;
            let p = &pairs[k];
            for i in 0..p.t.len() {
                let (m, s) = (q.to_report(p.measured[i]), q.to_report(p.simulated[i]));
                let mut values = BTreeMap::new();
                values.insert(fields[0].clone(), m);
                values.insert(fields[1].clone(), s);
                values.insert(fields[2].clone(), s - m);
                let msg = ReplayMsg {
                    t_s: p.t[i],
                    values,
                };
                let data = serde_json::to_vec(&msg).map_err(|e| Error::output(&partial, e))?;
                let ns = (p.t[i] * 1e9).round().max(0.0) as u64;
                w.write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: ch,
                        sequence: i as u32,
                        log_time: ns,
                        publish_time: ns,
                    },
                    &data,
                )
                .map_err(merr)?;
            }
        }
        let fit = serde_json::to_vec_pretty(report).map_err(|e| Error::output(&partial, e))?;
        w.attach(&mcap::Attachment {
            log_time: 0,
            create_time: crate::log::meta::unix_ns(std::time::SystemTime::now()),
            name: "fit.json".into(),
            media_type: "application/json".into(),
            data: std::borrow::Cow::Owned(fit),
        })
        .map_err(merr)?;
        w.finish().map_err(merr)?;
        drop(w);
    }
    file.commit()?;
    let _ = std::fs::remove_file(twin_mcap);
    Ok(())
}
