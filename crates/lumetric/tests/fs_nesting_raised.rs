//! With `--limit nesting` raised far above the default, FileStorage files nested
//! ~150,000 levels deep are read, walked and dropped without overflowing the stack
//! (the readers and `FsNode`'s drop are iterative). Its own test binary: it changes the
//! process-wide limits.

use lumetric::geom::opencv::{FileStorage, FsNode};
use lumetric::limits::{self, Limit};

#[test]
fn very_deep_files_parse_and_drop_when_the_limit_allows() {
    let mut l = limits::get();
    l.set(Limit::Nesting, 1_000_000);
    limits::set(l);
    let levels = 150_000;
    let text = format!(
        "<?xml version=\"1.0\"?>\n<opencv_storage>\n{}42{}</opencv_storage>\n",
        "<a>".repeat(levels),
        "</a>".repeat(levels)
    );
    // Run on a thread with a small (256 KiB) stack: recursion of any depth would overflow it.
    let handle = std::thread::Builder::new()
        .stack_size(256 << 10)
        .spawn(move || {
            let fs = FileStorage::parse(&text, "deep.xml").expect("parses under the raised limit");
            let mut node = fs.get("a").expect("a");
            let mut depth = 1;
            while let FsNode::Map(m) = node {
                node = &m[0].1;
                depth += 1;
            }
            assert_eq!((depth, node), (levels, &FsNode::Int(42)));
            drop(fs);
            // YAML: as deep as 1 MB of indentation allows.
            let mut yaml = String::from("%YAML:1.0\n---\n");
            for d in 0..1400 {
                yaml.push_str(&format!("{}k{d}:\n", " ".repeat(d)));
            }
            yaml.push_str(&format!("{}v: 1\n", " ".repeat(1400)));
            let fs = FileStorage::parse(&yaml, "deep.yml").expect("parses under the raised limit");
            assert!(matches!(fs.get("k0"), Some(FsNode::Map(_))));
        })
        .expect("thread");
    handle.join().expect("no overflow, no panic");
}
