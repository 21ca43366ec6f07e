//! Keyword tables: each closed set of YAML keywords (`kind:`, `function:`, `structure:` ...) is
//! an enum that owns its table, so that validation parses a keyword once, matches the enum
//! exhaustively and lists the valid keywords in messages from the same table.

/// A closed set of YAML keywords (the values of `kind:`, `function:`, `structure:` ...): an
/// enum that owns its keyword table.
pub trait KeywordSet: Copy + 'static {
    /// Every value, in the order the keywords are listed in messages.
    const ALL: &'static [Self];
    /// The keyword as written in a model file.
    fn keyword(self) -> &'static str;
    /// The value written as `keyword`, if any.
    fn from_keyword(keyword: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.keyword() == keyword)
    }
}

/// Implements [`KeywordSet`] (and the same inherent items) for a plain enum from one table of
/// `Variant => "keyword"`; a variant missing from the table does not compile.
macro_rules! keywords {
    ($ty:ident { $($variant:ident => $kw:literal),+ $(,)? }) => {
        impl $ty {
            /// Every value, in the order the keywords are listed in messages.
            pub const ALL: &'static [$ty] = &[$($ty::$variant),+];
            /// The keyword as written in a model file.
            pub fn keyword(self) -> &'static str {
                match self {
                    $($ty::$variant => $kw),+
                }
            }
            /// The value written as `keyword`, if any.
            pub fn from_keyword(keyword: &str) -> Option<Self> {
                <Self as KeywordSet>::from_keyword(keyword)
            }
        }
        impl KeywordSet for $ty {
            const ALL: &'static [$ty] = $ty::ALL;
            fn keyword(self) -> &'static str {
                $ty::keyword(self)
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::types::*;

    fn round_trip<T: KeywordSet + PartialEq + std::fmt::Debug>() {
        for (i, k) in T::ALL.iter().enumerate() {
            assert_eq!(T::from_keyword(k.keyword()), Some(*k));
            assert!(T::ALL[..i].iter().all(|o| o.keyword() != k.keyword()));
        }
        assert_eq!(T::from_keyword("no_such_keyword"), None);
    }

    #[test]
    fn every_table_round_trips() {
        round_trip::<CouplingKeyword>();
        round_trip::<ReferenceKeyword>();
        round_trip::<SwitchFunction>();
        round_trip::<Structure>();
        round_trip::<Projection>();
        round_trip::<NoiseKind>();
        round_trip::<PlantKind>();
        round_trip::<FaultOutput>();
        round_trip::<ZeroHandling>();
        assert_eq!(CouplingKeyword::ALL.len(), 3);
        assert_eq!(ReferenceKeyword::ALL.len(), 5);
    }
}
