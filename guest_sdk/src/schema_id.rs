//! Schema identifiers: a document's `schema` field must name exactly the version we speak.

macro_rules! schema_id {
    ($(#[$meta:meta])* $name:ident = $id:literal) => {
        $(#[$meta])*
        #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
        pub struct $name;

        impl $name {
            /// The identifier as written in documents.
            pub const ID: &'static str = $id;
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(Self::ID)
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let found = String::deserialize(d)?;
                if found == Self::ID {
                    Ok($name)
                } else {
                    Err(serde::de::Error::custom(format!(
                        "{}: expected `{}`, found `{}`",
                        $crate::doc::WRONG_SCHEMA_PREFIX,
                        Self::ID,
                        found
                    )))
                }
            }
        }

        #[cfg(feature = "schema")]
        impl schemars::JsonSchema for $name {
            fn schema_name() -> std::borrow::Cow<'static, str> {
                stringify!($name).into()
            }
            fn inline_schema() -> bool {
                true
            }
            fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
                schemars::json_schema!({ "type": "string", "const": $id })
            }
        }
    };
}

schema_id!(
    /// `airlock.plan-request/v1`
    PlanRequestSchema = "airlock.plan-request/v1"
);
schema_id!(
    /// `airlock.plan-output/v1`
    PlanOutputSchema = "airlock.plan-output/v1"
);
