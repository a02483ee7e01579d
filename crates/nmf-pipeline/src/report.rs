//! Reports of the demo and the experiments: written in Markdown, and rendered from it as
//! one self-contained HTML page.

use std::path::Path;

use base64::Engine;
use nmf_sim::Summary;

use crate::error::{Context, Error, Result};

/// One piece of a report.
pub enum Block {
    Heading(String),
    Text(String),
    Table(Vec<String>, Vec<Vec<String>>),
    /// A PNG next to the report, and its caption.
    Image(String, String),
    Code(String),
}

/// The report in Markdown (GitHub tables).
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

const STYLE: &str = "body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4}\
table{border-collapse:collapse}td,th{border:1px solid #999;padding:4px 10px}\
img{max-width:100%}pre{background:#f4f4f4;padding:1em;overflow:auto;max-height:30em}";

/// A Markdown report as one HTML page (rendered by pulldown-cmark), the PNGs it links
/// (relative to `dir`) inlined as data URIs so the page stands alone.
pub fn html(title: &str, markdown: &str, dir: &Path) -> Result<String> {
    use pulldown_cmark::{Event, Options, Parser, Tag};
    let mut failed = None;
    let events = Parser::new_ext(markdown, Options::ENABLE_TABLES).map(|event| match event {
        Event::Start(Tag::Image {
            link_type,
            dest_url,
            title,
            id,
        }) if !dest_url.contains(':') => {
            let path = dir.join(dest_url.as_ref());
            let url = match std::fs::read(&path) {
                Ok(bytes) => format!(
                    "data:image/png;base64,{}",
                    base64::engine::general_purpose::STANDARD.encode(bytes)
                ),
                Err(e) => {
                    failed.get_or_insert(Error::io(&path, e));
                    dest_url.to_string()
                }
            };
            Event::Start(Tag::Image {
                link_type,
                dest_url: url.into(),
                title,
                id,
            })
        }
        other => other,
    });
    let mut body = String::new();
    pulldown_cmark::html::push_html(&mut body, events);
    if let Some(e) = failed {
        return Err(e).context("cannot inline an image of the report");
    }
    let mut escaped = String::new();
    pulldown_cmark_escape::escape_html(&mut escaped, title).expect("writing to a String");
    let title = escaped;
    Ok(format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{title}</title><style>{STYLE}</style></head><body>\n{body}</body></html>\n"
    ))
}

/// Writes `report.md` and `report.html` into `dir`.
pub fn write(dir: &Path, title: &str, blocks: &[Block]) -> Result<()> {
    let md = markdown(title, blocks);
    nmf_core::io::write_atomically(&dir.join("report.md"), |w| w.write_all(md.as_bytes()))?;
    let page = html(title, &md, dir)?;
    nmf_core::io::write_atomically(&dir.join("report.html"), |w| w.write_all(page.as_bytes()))?;
    Ok(())
}

/// The run summary of a reaching run's output directory (its summary.json).
pub fn read_summary(dir: &Path) -> Result<Summary> {
    #[derive(serde::Deserialize)]
    struct Doc {
        summary: Summary,
    }
    let doc: Doc = crate::read_json(&dir.join("summary.json"))?;
    Ok(doc.summary)
}
