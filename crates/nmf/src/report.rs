//! What `nmf demo` and `nmf experiment` share: running CLI commands in-process as
//! stages that are skipped once their output is complete (and resumed where the command
//! can), and reports written both as Markdown and as self-contained HTML.

use std::path::Path;

use anyhow::{Context, Result};
use base64::Engine;
use nmf_sim::Summary;

/// One piece of a report, rendered both as Markdown and as HTML.
pub enum Block {
    Heading(String),
    Text(String),
    Table(Vec<String>, Vec<Vec<String>>),
    /// A PNG next to the report, and its caption.
    Image(String, String),
    Code(String),
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

pub fn markdown(title: &str, blocks: &[Block]) -> String {
    let mut s = format!("# {title}\n\n");
    for b in blocks {
        match b {
            Block::Heading(h) => s += &format!("## {h}\n\n"),
            Block::Text(t) => s += &format!("{t}\n\n"),
            Block::Table(head, rows) => {
                s += &format!("| {} |\n", head.join(" | "));
                s += &format!("|{}\n", "---|".repeat(head.len()));
                for r in rows {
                    s += &format!("| {} |\n", r.join(" | "));
                }
                s += "\n";
            }
            Block::Image(file, caption) => s += &format!("![{caption}]({file})\n\n*{caption}*\n\n"),
            Block::Code(c) => s += &format!("```toml\n{c}```\n\n"),
        }
    }
    s
}

/// The report as one HTML page, the PNGs (relative to `dir`) inlined.
pub fn html(title: &str, blocks: &[Block], dir: &Path) -> Result<String> {
    let mut s = format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{0}</title>\
         <style>body{{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}}\
         table{{border-collapse:collapse}}td,th{{border:1px solid #999;padding:4px 10px;text-align:right}}\
         td:first-child,th:first-child{{text-align:left}}img{{max-width:100%}}\
         pre{{background:#f4f4f4;padding:1em;overflow:auto;max-height:30em}}</style></head><body>\n\
         <h1>{0}</h1>\n",
        escape(title)
    );
    for b in blocks {
        match b {
            Block::Heading(h) => s += &format!("<h2>{}</h2>\n", escape(h)),
            Block::Text(t) => s += &format!("<p>{}</p>\n", escape(t)),
            Block::Table(head, rows) => {
                s += "<table><tr>";
                for h in head {
                    s += &format!("<th>{}</th>", escape(h));
                }
                s += "</tr>\n";
                for r in rows {
                    s += "<tr>";
                    for c in r {
                        s += &format!("<td>{}</td>", escape(c));
                    }
                    s += "</tr>\n";
                }
                s += "</table>\n";
            }
            Block::Image(file, caption) => {
                let path = dir.join(file);
                let bytes =
                    std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
                let data = base64::engine::general_purpose::STANDARD.encode(bytes);
                s += &format!(
                    "<figure><img src=\"data:image/png;base64,{data}\" alt=\"{0}\"><figcaption>{0}</figcaption></figure>\n",
                    escape(caption)
                );
            }
            Block::Code(c) => {
                s += &format!(
                    "<details><summary>configuration</summary><pre>{}</pre></details>\n",
                    escape(c)
                )
            }
        }
    }
    s += "</body></html>\n";
    Ok(s)
}

/// Writes `report.md` and `report.html` into `dir`.
pub fn write(dir: &Path, title: &str, blocks: &[Block]) -> Result<()> {
    let md = markdown(title, blocks);
    nmf_core::io::write_atomically(&dir.join("report.md"), |w| w.write_all(md.as_bytes()))?;
    let page = html(title, blocks, dir)?;
    nmf_core::io::write_atomically(&dir.join("report.html"), |w| w.write_all(page.as_bytes()))?;
    Ok(())
}

/// A path as a command-line argument.
pub fn arg(path: &Path) -> Result<&str> {
    path.to_str()
        .with_context(|| format!("{}: not a UTF-8 path", path.display()))
}

/// Runs one CLI command in-process (`nmf --config C …`).
pub fn stage(config: &Path, quiet: bool, args: &[&str]) -> Result<()> {
    let mut argv = vec!["nmf", "--config", arg(config)?];
    argv.extend_from_slice(args);
    let cli = <crate::Cli as clap::Parser>::try_parse_from(&argv)
        .with_context(|| format!("stage {args:?}"))?;
    match crate::run(cli, quiet)? {
        0 => Ok(()),
        code => anyhow::bail!("stage `nmf {}` exited with {code}", args.join(" ")),
    }
}

/// `nmf generate` into `data` unless a finished dataset is there; resumes a partial one.
pub fn generate(
    config: &Path,
    quiet: bool,
    object: &str,
    trajectories: u64,
    extra: &[&str],
    data: &Path,
) -> Result<()> {
    if data.join("manifest.json").exists() {
        return Ok(());
    }
    let n = trajectories.to_string();
    let mut a = vec![
        "generate",
        object,
        "--trajectories",
        &n,
        "--out",
        arg(data)?,
    ];
    a.extend_from_slice(extra);
    if data.exists() {
        a.push("--resume");
    }
    stage(config, quiet, &a)
}

/// `nmf train` of `model` on `data` up to `epochs`, unless it has them; resumes from the
/// last checkpoint.
pub fn train(config: &Path, quiet: bool, data: &Path, model: &Path, epochs: usize) -> Result<()> {
    if nmf_model::ValueField::load(model).is_ok_and(|f| f.description.epochs >= epochs) {
        return Ok(());
    }
    let e = epochs.to_string();
    let mut a = vec![
        "train",
        "--data",
        arg(data)?,
        "--out",
        arg(model)?,
        "--epochs",
        &e,
    ];
    if model.join(nmf_model::checkpoint::DESCRIPTION).exists() {
        a.push("--resume");
    }
    stage(config, quiet, &a)
}

/// `nmf eval reach` into `out` unless its summary is there; `controller` is
/// `["--model", M]` or `["--oracle", "--object", O]`.
pub fn reach(
    config: &Path,
    quiet: bool,
    controller: &[&str],
    mode: &str,
    episodes: usize,
    steps: usize,
    out: &Path,
) -> Result<()> {
    if out.join("summary.json").exists() {
        return Ok(());
    }
    let (e, s) = (episodes.to_string(), steps.to_string());
    let mut a = vec![
        "eval",
        "reach",
        "--mode",
        mode,
        "--episodes",
        &e,
        "--steps",
        &s,
        "--out",
        arg(out)?,
    ];
    a.extend_from_slice(controller);
    stage(config, quiet, &a)
}

/// The run summary of an `nmf eval reach` output directory.
pub fn read_summary(dir: &Path) -> Result<Summary> {
    let path = dir.join("summary.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let doc: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    serde_json::from_value(doc["summary"].clone())
        .with_context(|| format!("{}: no run summary", path.display()))
}
