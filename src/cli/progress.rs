//! Progress of runs over many sequences: an overall bar (sequences) and the current sequence's
//! bar (RPM jobs done, events read, events/s), redrawn four times a second so a long sequence
//! never looks like a hang. When stderr is not a terminal (batch jobs, CI logs) the bars are
//! replaced by one line per finished sequence and a line every 10 s on a long one.

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

const LOG_EVERY: Duration = Duration::from_secs(10);

pub struct RunProgress {
    multi: MultiProgress,
    overall: ProgressBar,
    current: ProgressBar,
    /// Bars on a terminal; plain lines otherwise.
    tty: bool,
    quiet: bool,
    state: Mutex<State>,
}

struct State {
    id: String,
    started: Instant,
    last_line: Instant,
}

fn style(t: &str) -> ProgressStyle {
    ProgressStyle::with_template(t)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

impl RunProgress {
    /// `what` names the work (`eval`, `tune`); `total` sequences.
    pub fn new(total: u64, what: &str, quiet: bool) -> RunProgress {
        let tty = !quiet && std::io::stderr().is_terminal();
        let target =
            if tty { ProgressDrawTarget::stderr_with_hz(4) } else { ProgressDrawTarget::hidden() };
        let multi = MultiProgress::with_draw_target(target);
        let overall = multi.add(ProgressBar::new(total));
        overall.set_style(style(&format!(
            "{what:>6} [{{bar:30}}] {{pos}}/{{len}} sequences, {{elapsed}} elapsed, ETA {{eta}}"
        )));
        let current = multi.add(ProgressBar::new(0));
        current.set_style(style("  {msg} [{bar:30}] {pos}/{len} RPM jobs, {elapsed}, ETA {eta}"));
        if tty {
            overall.enable_steady_tick(Duration::from_millis(250));
            current.enable_steady_tick(Duration::from_millis(250));
        }
        let now = Instant::now();
        RunProgress {
            multi,
            overall,
            current,
            tty,
            quiet,
            state: Mutex::new(State { id: String::new(), started: now, last_line: now }),
        }
    }

    /// A sequence starts; `bytes` is its event file's size, shown until events are counted.
    pub fn start(&self, id: &str, bytes: Option<u64>) {
        let now = Instant::now();
        if let Ok(mut s) = self.state.lock() {
            *s = State { id: id.to_string(), started: now, last_line: now };
        }
        self.current.reset();
        self.current.set_length(0);
        let size = bytes
            .map_or("no event file".to_string(), |b| format!("{:.1} MB of events", b as f64 / 1e6));
        self.current.set_message(format!("sequence {id}: {size}"));
    }

    /// RPM estimation of the current sequence advanced.
    pub fn rpm(&self, p: crate::rpm::Progress) {
        self.current.set_length(p.jobs_total);
        self.current.set_position(p.jobs_done);
        let Ok(mut s) = self.state.lock() else { return };
        let secs = s.started.elapsed().as_secs_f64().max(1e-3);
        let rate = p.events_read as f64 / secs;
        self.current.set_message(format!(
            "sequence {}: {:.1} M events read, processed at {:.2} M events/s",
            s.id,
            p.events_read as f64 / 1e6,
            rate / 1e6
        ));
        if !self.tty && !self.quiet && s.last_line.elapsed() >= LOG_EVERY {
            s.last_line = Instant::now();
            eprintln!(
                "rotorcast: sequence {}: {}/{} RPM jobs, {:.1} M events (processed at {:.2} M events/s), {:.0} s",
                s.id,
                p.jobs_done,
                p.jobs_total,
                p.events_read as f64 / 1e6,
                rate / 1e6,
                secs
            );
        }
    }

    /// The current sequence finished; `outcome` is what the line says (`scored`, the error);
    /// `events` read from its file and their mean rate, when it was read.
    pub fn finish(&self, outcome: &str, events: Option<(u64, Option<f64>)>) {
        self.overall.inc(1);
        if self.quiet {
            return;
        }
        let (id, secs) = self
            .state
            .lock()
            .map_or((String::new(), 0.0), |s| (s.id.clone(), s.started.elapsed().as_secs_f64()));
        // The recording's own rate makes subsampled recordings visible.
        let ev = events.map_or(String::new(), |(n, rate)| {
            format!(
                "{n} events read (recorded at {} events/s), ",
                rate.map_or("-".into(), |r| format!("{:.2} M", r / 1e6))
            )
        });
        let line = format!(
            "rotorcast: [{}/{}] sequence {id}: {ev}{outcome} in {secs:.1} s",
            self.overall.position(),
            self.overall.length().unwrap_or(0)
        );
        self.println(&line);
    }

    /// A warning about the data: printed also with `--quiet` (which hides progress and notes).
    pub fn warn(&self, msg: &str) {
        self.print(&format!("rotorcast: warning: {msg}"));
    }

    /// A line on stderr that does not tear the bars (not with `--quiet`).
    pub fn println(&self, line: &str) {
        if !self.quiet {
            self.print(line);
        }
    }

    fn print(&self, line: &str) {
        if self.tty {
            self.multi.suspend(|| eprintln!("{line}"));
        } else {
            eprintln!("{line}");
        }
    }

    pub fn done(&self) {
        self.current.finish_and_clear();
        self.overall.finish_and_clear();
    }
}
