//! The page: one self-contained `index.html` (inline style, no script, no network) that shows
//! the figure files beside it, and `summary.md` with the tables and the PNGs for documents.

use crate::chart::escape;
use crate::page::{Figure, Gallery, Item, Section, Table};

const STYLE: &str = "body{font-family:Ubuntu,'DejaVu Sans',Arial,sans-serif;max-width:1320px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
h1{font-size:1.7em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}h3{font-size:1.05em;margin-bottom:.3em}\
figure{margin:1em 0 2em}figure img{max-width:100%;border:1px solid #ddd}figcaption{font-size:.9em;color:#444;max-width:1000px}\
table{border-collapse:collapse;font-size:.88em;margin:.5em 0}td,th{border:1px solid #ccc;padding:.25em .5em;text-align:left;vertical-align:top}\
th{background:#f2f2f2}.na{color:#8a5a00;background:#fff6e0;border-left:4px solid #e0a000;padding:.4em .8em}\
.partial{color:#a00000;font-weight:bold}.complete{color:#006000}.gallery{display:flex;flex-wrap:wrap;gap:8px}\
.gallery figure{margin:0;width:260px}.gallery img{width:260px}.gallery figcaption{font-size:.75em}";

/// The whole page.
pub fn page(title: &str, intro: &str, sections: &[Section]) -> String {
    let mut out = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{t}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>{t}</h1>\n<p>{}</p>\n",
        escape(intro),
        t = escape(title)
    );
    out.push_str("<nav><ul>\n");
    for (k, s) in sections.iter().enumerate() {
        out.push_str(&format!("<li><a href=\"#s{k}\">{}</a></li>\n", escape(&s.title)));
    }
    out.push_str("</ul></nav>\n");
    for (k, s) in sections.iter().enumerate() {
        out.push_str(&format!("<section id=\"s{k}\">\n<h2>{}</h2>\n", escape(&s.title)));
        for item in &s.items {
            out.push_str(&item_html(item));
        }
        out.push_str("</section>\n");
    }
    out.push_str("</body>\n</html>\n");
    out
}

fn item_html(item: &Item) -> String {
    match item {
        Item::Figure(f) => figure_html(f),
        Item::Table(t) => table_html(t),
        Item::Gallery(g) => gallery_html(g),
        Item::NotAvailable(why) => format!("<p class=\"na\">Not available: {}</p>\n", escape(why)),
    }
}

fn figure_html(f: &Figure) -> String {
    let shown = f.files.first().map(String::as_str).unwrap_or("");
    let links: Vec<String> = f.files.iter().map(|file| format!("<a href=\"{0}\">{0}</a>", escape(file))).collect();
    format!(
        "<figure>\n<h3>{}</h3>\n<img src=\"{}\" alt=\"{}\">\n<figcaption>{} Files: {}.</figcaption>\n</figure>\n",
        escape(&f.title),
        escape(shown),
        escape(&f.title),
        escape(&f.caption),
        links.join(", ")
    )
}

fn table_html(t: &Table) -> String {
    let mut out = format!("<h3>{}</h3>\n<table>\n<tr>", escape(&t.title));
    for h in &t.header {
        out.push_str(&format!("<th>{}</th>", escape(h)));
    }
    out.push_str("</tr>\n");
    for row in &t.rows {
        out.push_str("<tr>");
        for cell in row {
            let class = match cell.as_str() {
                "partial" => " class=\"partial\"",
                "complete" => " class=\"complete\"",
                _ => "",
            };
            out.push_str(&format!("<td{class}>{}</td>", escape(cell)));
        }
        out.push_str("</tr>\n");
    }
    out.push_str(&format!("</table>\n<p><small>{}</small></p>\n", escape(&t.caption)));
    out
}

fn gallery_html(g: &Gallery) -> String {
    let mut out = format!("<h3>{}</h3>\n<p><small>{}</small></p>\n<div class=\"gallery\">\n", escape(&g.title), escape(&g.caption));
    for (file, caption) in &g.pictures {
        out.push_str(&format!(
            "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>\n",
            escape(file),
            escape(caption),
            escape(caption)
        ));
    }
    out.push_str("</div>\n");
    out
}

/// Markdown for documents (`docs/results/*.md`): the tables, the figures as PNG (SVG where a
/// figure has no PNG) and every "not available" note, section by section. Figure links are
/// `link_prefix` + the file's name in the report folder.
pub fn markdown(title: &str, intro: &str, sections: &[Section], link_prefix: &str) -> String {
    let mut out = format!("# {title}\n\n{intro}\n\n");
    for s in sections {
        out.push_str(&format!("## {}\n\n", s.title));
        for item in &s.items {
            match item {
                Item::Table(t) => out.push_str(&table_md(t)),
                Item::Figure(f) => {
                    let file = f.files.iter().find(|n| n.ends_with(".png") || n.ends_with(".gif")).or(f.files.first());
                    out.push_str(&format!(
                        "### {}\n\n![{}]({link_prefix}{})\n\n{}\n\n",
                        f.title,
                        f.title,
                        file.map_or("", String::as_str),
                        f.caption
                    ));
                }
                Item::Gallery(g) => {
                    out.push_str(&format!("### {}\n\n{} ({} pictures, see index.html)\n\n", g.title, g.caption, g.pictures.len()))
                }
                Item::NotAvailable(why) => out.push_str(&format!("*Not available: {why}*\n\n")),
            }
        }
    }
    out
}

fn table_md(t: &Table) -> String {
    let cell = |s: &str| s.replace('|', "\\|");
    let mut out = format!(
        "### {}\n\n| {} |\n|{}\n",
        t.title,
        t.header.iter().map(|h| cell(h)).collect::<Vec<_>>().join(" | "),
        "---|".repeat(t.header.len())
    );
    for row in &t.rows {
        out.push_str(&format!("| {} |\n", row.iter().map(|c| cell(c)).collect::<Vec<_>>().join(" | ")));
    }
    out.push_str(&format!("\n{}\n\n", t.caption));
    out
}
