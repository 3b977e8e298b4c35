//! Named choices: the enums a user picks from by name (`--accel bvh4`,
//! `--triangle fast`, a scene's `sampler = "jitter"`). Each has its list of
//! values, its names, `FromStr` (with an error listing the names) and
//! `Display`, written once by [`named_enum!`](crate::named_enum) (which
//! also gives the enum inherent `ALL`, `name` and `parse`). The command line turns them
//! into clap arguments in [`crate::cli`]; no kernel module depends on clap.

/// A choice among named values.
pub trait Named: Copy + Sized + 'static {
    /// What is chosen, for error messages ("accelerator").
    const WHAT: &'static str;
    /// Every value, in the order they are listed.
    const ALL: &'static [Self];
    /// The value's name.
    fn name(self) -> &'static str;
    /// The value named `s`, if any.
    fn parse(s: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == s)
    }
    /// The names of every value, comma-separated.
    fn names() -> String {
        Self::ALL
            .iter()
            .map(|v| v.name())
            .collect::<Vec<_>>()
            .join(", ")
    }
    /// `FromStr`'s error: the unknown name and the names there are.
    fn unknown(s: &str) -> String {
        format!("unknown {} `{s}` (one of {})", Self::WHAT, Self::names())
    }
}

/// `named_enum!(Type, "what", [Variant => "name", ...])`: [`Named`],
/// `FromStr` and `Display` for an enum of unit variants.
#[macro_export]
macro_rules! named_enum {
    ($ty:ident, $what:literal, [$($v:ident => $name:literal),+ $(,)?]) => {
        impl $ty {
            /// Every value, in the order they are listed.
            pub const ALL: &'static [Self] = &[$($ty::$v),+];
            /// The value's name.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$v => $name),+
                }
            }
            /// The value named `s`, if any.
            pub fn parse(s: &str) -> Option<Self> {
                <$ty as $crate::names::Named>::parse(s)
            }
        }
        impl $crate::names::Named for $ty {
            const WHAT: &'static str = $what;
            const ALL: &'static [Self] = $ty::ALL;
            fn name(self) -> &'static str {
                $ty::name(self)
            }
        }
        impl std::str::FromStr for $ty {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                <$ty as $crate::names::Named>::parse(s)
                    .ok_or_else(|| <$ty as $crate::names::Named>::unknown(s))
            }
        }
        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str($crate::names::Named::name(*self))
            }
        }
    };
}
