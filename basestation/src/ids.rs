//! The names agents and tasks go by: a scenario gives them, the link's Hello carries an
//! agent's, and the log and the UI quote them. As newtypes, an agent's name cannot be
//! passed where a task's is meant, and the executive keys its tables by them.
//!
//! Both serialise as the bare string (`serde(transparent)`), so scenario files, plans,
//! the mission log and the UI's JSON read exactly as they did with plain strings.

use std::borrow::Borrow;
use std::fmt;

use serde::{Deserialize, Serialize};

macro_rules! id_type {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name(String);

        impl $name {
            /// The name as the scenario spells it.
            pub fn as_str(&self) -> &str {
                &self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(&self.0)
            }
        }

        impl From<&str> for $name {
            fn from(s: &str) -> Self {
                Self(s.to_string())
            }
        }

        impl From<String> for $name {
            fn from(s: String) -> Self {
                Self(s)
            }
        }

        impl From<&String> for $name {
            fn from(s: &String) -> Self {
                Self(s.clone())
            }
        }

        impl From<$name> for String {
            fn from(id: $name) -> Self {
                id.0
            }
        }

        impl From<&$name> for String {
            fn from(id: &$name) -> Self {
                id.0.clone()
            }
        }

        impl Borrow<str> for $name {
            fn borrow(&self) -> &str {
                &self.0
            }
        }

        impl AsRef<str> for $name {
            fn as_ref(&self) -> &str {
                &self.0
            }
        }

        impl PartialEq<str> for $name {
            fn eq(&self, other: &str) -> bool {
                self.0 == other
            }
        }

        impl PartialEq<&str> for $name {
            fn eq(&self, other: &&str) -> bool {
                self.0 == *other
            }
        }

        impl PartialEq<String> for $name {
            fn eq(&self, other: &String) -> bool {
                &self.0 == other
            }
        }

        impl PartialEq<$name> for str {
            fn eq(&self, other: &$name) -> bool {
                self == other.0
            }
        }

        impl PartialEq<$name> for &str {
            fn eq(&self, other: &$name) -> bool {
                *self == other.0
            }
        }

        impl PartialEq<$name> for String {
            fn eq(&self, other: &$name) -> bool {
                *self == other.0
            }
        }
    };
}

id_type!(
    /// An agent's name (`rover1`, `astronaut0`): unique in its scenario, and the name
    /// its Hello registers on the link.
    AgentId
);

id_type!(
    /// A task's name (`t3`): unique in its scenario. On the link a task goes by its
    /// index in the scenario instead, which the executive maps back to this name.
    TaskId
);

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    #[test]
    fn an_id_reads_and_writes_as_the_bare_string() {
        let id = AgentId::from("rover1");
        assert_eq!(
            serde_json::to_string(&id).ok().as_deref(),
            Some("\"rover1\"")
        );
        let back: TaskId = serde_json::from_str("\"t3\"").expect("a string is a task id");
        assert_eq!(back, "t3");
        assert_eq!(back.to_string(), "t3");
    }

    #[test]
    fn a_table_keyed_by_id_is_looked_up_by_the_name_alone() {
        let table: HashMap<AgentId, usize> = [(AgentId::from("rover1"), 1)].into();
        assert_eq!(table.get("rover1"), Some(&1));
        assert_eq!(table.get("rover2"), None);
    }
}
