//! SV203 command lines: every command of devices.md §1, spelled as the board reads
//! it, and the packing of several commands into one line of at most 20 characters.

use core::fmt::Write as _;

use heapless::String;

use super::types::{BoardId, ServoId, ServoPosition};

/// Longest line a board accepts, counting the closing CR (devices.md §1: a
/// 10-character line is `BD1SV3M85` plus its CR). Longer lines are discarded whole.
pub const MAX_LINE_CHARS: usize = 20;
/// Ends every line.
pub const LINE_END: u8 = b'\r';
/// RAM address of servo 1's position; servo n is at `SERVO_POSITION_RAM_BASE + n`.
pub const SERVO_POSITION_RAM_BASE: u8 = 50;
/// Highest EEPROM address (`WE`/`RE`).
pub const EEPROM_MAX_ADDRESS: u16 = 8190;

/// One SV203 command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Command {
    /// `BDn`: address board n (0 = every board) from here on.
    SelectBoard(BoardId),
    /// `SVn`: address servo n from here on.
    SelectServo(ServoId),
    /// `Mn`: move the selected servo to an absolute position.
    Move(ServoPosition),
    /// `In`: move the selected servo by a signed step.
    MoveRelative(i8),
    /// `Dn`: the board waits n ms (1..=65535) before the next command.
    Delay(u16),
    /// `PSn`: set output pin n (1..=8).
    PinSet(u8),
    /// `PCn`: clear output pin n.
    PinClear(u8),
    /// `PTn`: toggle output pin n.
    PinToggle(u8),
    /// `ADn`: read A/D channel n (1..=5); answers.
    ReadAdc(u8),
    /// `SOn`: shift a byte out on SPI.
    SpiOut(u8),
    /// `SI`: shift a byte in on SPI; answers.
    SpiIn,
    /// `WRm n`: write RAM address m.
    RamWrite(u8, u8),
    /// `RRm`: read RAM address m; answers.
    RamRead(u8),
    /// `WEm n`: write EEPROM address m (0..=8190).
    EepromWrite(u16, u8),
    /// `REm`: read EEPROM address m; answers.
    EepromRead(u16),
    /// `?`: the help text; answers.
    Help,
}

impl Command {
    /// Whether the board answers this command.
    pub fn answers(&self) -> bool {
        matches!(
            self,
            Command::ReadAdc(_)
                | Command::SpiIn
                | Command::RamRead(_)
                | Command::EepromRead(_)
                | Command::Help
        )
    }

    /// Whether every argument is inside the range the board accepts (the board
    /// silently ignores the others, so the driver refuses them up front).
    pub fn in_range(&self) -> bool {
        match *self {
            Command::Delay(ms) => ms >= 1,
            Command::PinSet(n) | Command::PinClear(n) | Command::PinToggle(n) => {
                (1..=8).contains(&n)
            }
            Command::ReadAdc(n) => (1..=5).contains(&n),
            Command::EepromWrite(m, _) | Command::EepromRead(m) => m <= EEPROM_MAX_ADDRESS,
            _ => true,
        }
    }

    fn spell(&self, out: &mut String<32>) {
        // Writing into a 32-byte string cannot overflow: the longest spelling is
        // `WE8190 255` (10 characters).
        let _ = match *self {
            Command::SelectBoard(b) => write!(out, "BD{}", b.0),
            Command::SelectServo(s) => write!(out, "SV{}", s.get()),
            Command::Move(p) => write!(out, "M{}", p.0),
            Command::MoveRelative(step) => write!(out, "I{step}"),
            Command::Delay(ms) => write!(out, "D{ms}"),
            Command::PinSet(n) => write!(out, "PS{n}"),
            Command::PinClear(n) => write!(out, "PC{n}"),
            Command::PinToggle(n) => write!(out, "PT{n}"),
            Command::ReadAdc(n) => write!(out, "AD{n}"),
            Command::SpiOut(byte) => write!(out, "SO{byte}"),
            Command::SpiIn => write!(out, "SI"),
            // The two numbers of WR/WE need a separator (devices.md §1).
            Command::RamWrite(m, n) => write!(out, "WR{m} {n}"),
            Command::RamRead(m) => write!(out, "RR{m}"),
            Command::EepromWrite(m, n) => write!(out, "WE{m} {n}"),
            Command::EepromRead(m) => write!(out, "RE{m}"),
            Command::Help => write!(out, "?"),
        };
    }

    /// How many characters the command takes on a line.
    pub fn spelled_len(&self) -> usize {
        let mut s = String::new();
        self.spell(&mut s);
        s.len()
    }
}

/// The command would push the line past [`MAX_LINE_CHARS`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LineFull;

/// One command line being built; always leaves room for its CR.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Line {
    text: String<MAX_LINE_CHARS>,
}

impl Line {
    /// An empty line.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a command, or refuses it whole if the line (with its CR) would be too long.
    pub fn push(&mut self, command: Command) -> Result<(), LineFull> {
        let mut spelled = String::<32>::new();
        command.spell(&mut spelled);
        if self.text.len() + spelled.len() + 1 > MAX_LINE_CHARS {
            return Err(LineFull);
        }
        self.text.push_str(&spelled).map_err(|_| LineFull)
    }

    /// Whether `commands` would all still fit.
    pub fn fits(&self, commands: &[Command]) -> bool {
        let extra: usize = commands.iter().map(Command::spelled_len).sum();
        self.text.len() + extra < MAX_LINE_CHARS
    }

    /// Whether nothing has been pushed.
    pub fn is_empty(&self) -> bool {
        self.text.is_empty()
    }

    /// The characters on the wire, without the CR.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// Characters on the wire including the CR.
    pub fn wire_len(&self) -> usize {
        self.text.len() + 1
    }

    /// The full line as sent, CR included.
    pub fn wire_bytes(&self) -> heapless::Vec<u8, MAX_LINE_CHARS> {
        let mut bytes = heapless::Vec::new();
        // Cannot overflow: `push` keeps the text one short of the capacity.
        let _ = bytes.extend_from_slice(self.text.as_bytes());
        let _ = bytes.push(LINE_END);
        bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo(n: u8) -> ServoId {
        ServoId::new(n).unwrap()
    }

    #[test]
    fn commands_are_spelled_as_the_board_reads_them() {
        let cases = [
            (Command::SelectBoard(BoardId(1)), "BD1"),
            (Command::SelectServo(servo(3)), "SV3"),
            (Command::Move(ServoPosition(85)), "M85"),
            (Command::MoveRelative(-20), "I-20"),
            (Command::Delay(500), "D500"),
            (Command::PinSet(2), "PS2"),
            (Command::PinClear(2), "PC2"),
            (Command::PinToggle(8), "PT8"),
            (Command::ReadAdc(5), "AD5"),
            (Command::SpiOut(171), "SO171"),
            (Command::SpiIn, "SI"),
            (Command::RamWrite(51, 20), "WR51 20"),
            (Command::RamRead(52), "RR52"),
            (Command::EepromWrite(8190, 7), "WE8190 7"),
            (Command::EepromRead(12), "RE12"),
            (Command::Help, "?"),
        ];
        for (command, text) in cases {
            let mut line = Line::new();
            line.push(command).unwrap();
            assert_eq!(line.as_str(), text);
            assert_eq!(command.spelled_len(), text.len());
        }
    }

    #[test]
    fn a_line_holds_nineteen_characters_and_its_carriage_return() {
        let mut line = Line::new();
        for c in [
            Command::SelectBoard(BoardId(1)),
            Command::SelectServo(servo(1)),
            Command::Move(ServoPosition(150)),
            Command::SelectServo(servo(2)),
            Command::Move(ServoPosition(150)),
        ] {
            line.push(c).unwrap();
        }
        assert_eq!(line.wire_len(), 18);
        assert_eq!(line.push(Command::SelectServo(servo(3))), Err(LineFull));
        assert_eq!(line.push(Command::Move(ServoPosition(5))), Ok(()));
        assert_eq!(line.wire_bytes().as_slice(), b"BD1SV1M150SV2M150M5\r");
        assert_eq!(line.wire_len(), MAX_LINE_CHARS);
    }

    #[test]
    fn out_of_range_arguments_are_flagged_before_they_reach_the_board() {
        assert!(!Command::ReadAdc(6).in_range());
        assert!(!Command::PinSet(0).in_range());
        assert!(!Command::Delay(0).in_range());
        assert!(!Command::EepromRead(8191).in_range());
        assert!(Command::EepromWrite(8190, 1).in_range());
    }
}
