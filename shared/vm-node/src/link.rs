//! The bridge's control file (`zenoh_bridge --control FILE`): the link's
//! state as one line of text, which the supervisor's link faults write and
//! the bridge reads every few milliseconds.

/// What a control file says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// Messages cross.
    Up,
    /// Nothing crosses.
    Cut,
    /// Arrivals are published this many µs late.
    Delay(u64),
}

impl LinkState {
    /// The state in a control file's text: `up`, `cut` or `delay <µs>`.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        match t.split_whitespace().collect::<Vec<_>>().as_slice() {
            ["up"] => Ok(Self::Up),
            ["cut"] => Ok(Self::Cut),
            ["delay", us] => match us.parse::<u64>() {
                Ok(us) if us <= 10_000_000 => Ok(Self::Delay(us)),
                _ => Err(format!("{t:?}: the delay is whole µs, at most 10 s")),
            },
            _ => Err(format!("{t:?}: one of `up`, `cut`, `delay <µs>`")),
        }
    }

    /// The file's text for this state.
    pub fn text(self) -> String {
        match self {
            Self::Up => "up\n".into(),
            Self::Cut => "cut\n".into(),
            Self::Delay(us) => format!("delay {us}\n"),
        }
    }

    /// Writes the state to `path` (by a rename: a reader never sees half).
    pub fn write(self, path: &std::path::Path) -> std::io::Result<()> {
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, self.text())?;
        std::fs::rename(&tmp, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_control_file_says_up_cut_or_a_delay() {
        assert_eq!(LinkState::parse("up\n"), Ok(LinkState::Up));
        assert_eq!(LinkState::parse(" cut "), Ok(LinkState::Cut));
        assert_eq!(LinkState::parse("delay 5000"), Ok(LinkState::Delay(5000)));
        for bad in [
            "",
            "down",
            "delay",
            "delay -1",
            "delay 5ms",
            "delay 99999999999",
        ] {
            assert!(LinkState::parse(bad).is_err(), "{bad:?}");
        }
        for s in [LinkState::Up, LinkState::Cut, LinkState::Delay(7)] {
            assert_eq!(LinkState::parse(&s.text()), Ok(s));
        }
    }
}
