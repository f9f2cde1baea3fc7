//! The proposal store: an OCI image layout (`oci-layout`, `index.json`, `blobs/sha256/…`).
//!
//! Every path is opened through one [`cap_std::fs::Dir`] for the store root, and the only names
//! ever joined to it are fixed (`index.json`, `blobs/sha256`) or hex digests computed here: no
//! name from a submission becomes a path. Blobs are content-addressed and immutable; every file
//! is written to a temporary name, fsynced, renamed into place and the directory fsynced.
//! Writers hold an exclusive lock on `airlock.lock` while they read and rewrite `index.json`.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use cap_std::ambient_authority;
use cap_std::fs::{Dir, OpenOptions};
use oci_spec::image::{Descriptor, Digest as OciDigest, ImageIndex, ImageManifest, MediaType};
use policy::Digest;
use serde::Serialize;

use crate::PromotionError;
use crate::receipt::Receipt;

pub use crate::canonical::canonical_json;
use crate::clock::now;
pub use crate::media::{
    ANN_GATE, ANN_KIND, ANN_MODULE_DIGEST, ANN_REF_NAME, ANN_SKILL_NAME, ANN_SKILL_VERSION,
    ANN_STATUS, ANN_SUBJECT, ANN_VERDICT, EMPTY_MEDIA_TYPE, RECEIPT_MEDIA_TYPE,
    WASM_CONFIG_MEDIA_TYPE, WASM_LAYER_MEDIA_TYPE,
};
use crate::media::{DSSE_MEDIA_TYPE, KIND_ATTESTATION, KIND_CANDIDATE, KIND_RECEIPT};
pub use crate::status::{CandidateStatus, UnknownStatus};

const EMPTY_JSON: &[u8] = b"{}";
const LOCK_FILE: &str = "airlock.lock";
const INDEX: &str = "index.json";
const LAYOUT: &str = "oci-layout";
const BLOBS: &str = "blobs/sha256";

/// An open proposal store.
#[derive(Debug)]
pub struct Store {
    root: Dir,
    path: PathBuf,
    /// The last `index.json` parsed, with the bytes it was parsed from: a read that finds the
    /// same bytes reuses it (verify and review ask for the index once per candidate).
    index_memo: std::sync::Mutex<Option<(Vec<u8>, ImageIndex)>>,
}

/// Signs a receipt (given with its blob digest) and returns the DSSE envelope bytes.
pub type Signer<'a> = dyn Fn(&Receipt, &Digest) -> Result<Vec<u8>, PromotionError> + 'a;

/// An artifact that refers to a manifest: its manifest digest and its index annotations.
pub type Referrer = (Digest, HashMap<String, String>);

/// The exclusive writer lock; released on drop.
#[derive(Debug)]
pub struct StoreLock {
    _file: std::fs::File,
}

/// A candidate as listed in `index.json`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct CandidateEntry {
    /// `sha256:` of the candidate manifest.
    pub manifest_digest: Digest,
    /// `sha256:` of the module (the implementation digest).
    pub module_digest: Digest,
    /// Skill name.
    pub skill_name: String,
    /// Skill version.
    pub skill_version: String,
    /// Status annotation.
    pub status: CandidateStatus,
    /// `org.opencontainers.image.ref.name`.
    pub reference: String,
}

/// What [`Store::record_candidate`] wrote.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Recorded {
    /// The candidate.
    pub candidate: CandidateEntry,
    /// Manifest digests of the receipts attached, in order.
    pub receipts: Vec<Digest>,
    /// True when the same module was already a candidate for this skill version.
    pub existed: bool,
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> PromotionError {
    let what = what.into();
    move |source| PromotionError::Io { what, source }
}

fn corrupt(message: impl Into<String>) -> PromotionError {
    PromotionError::Store {
        message: message.into(),
    }
}

/// The digest an OCI descriptor names, as the one digest type (a descriptor whose digest is
/// not `sha256:<64 hex>` is a store error).
pub fn oci_digest(d: &Descriptor) -> Result<Digest, PromotionError> {
    let text = d.digest().to_string();
    text.parse()
        .map_err(|e| corrupt(format!("descriptor digest `{text}`: {e}")))
}

fn descriptor(media_type: &str, bytes: &[u8]) -> Result<Descriptor, PromotionError> {
    let digest: OciDigest = Digest::of(bytes)
        .to_string()
        .parse()
        .map_err(|e| corrupt(format!("digest: {e}")))?;
    Ok(Descriptor::new(
        MediaType::from(media_type),
        bytes.len() as u64,
        digest,
    ))
}

impl Store {
    /// Opens the store at `path`, creating an empty layout when the directory does not exist
    /// or is empty (a non-empty directory without `oci-layout` is refused).
    pub fn open_or_init(path: &Path) -> Result<Self, PromotionError> {
        if !path.exists() {
            std::fs::create_dir_all(path)
                .map_err(io(format!("cannot create store `{}`", path.display())))?;
        }
        let root = Dir::open_ambient_dir(path, ambient_authority())
            .map_err(io(format!("cannot open store `{}`", path.display())))?;
        let store = Self {
            root,
            path: path.to_owned(),
            index_memo: std::sync::Mutex::default(),
        };
        let _lock = store.lock()?;
        if !store.root.exists(LAYOUT) {
            // What an interrupted init leaves (the lock, temporary files, an empty `blobs`, an
            // empty index) is finished, not refused: `oci-layout` is written last.
            let empty = canonical_json(&empty_index())
                .map_err(|e| corrupt(format!("cannot encode index: {e}")))?;
            let left_by_init = |name: &str| -> bool {
                name == LOCK_FILE
                    || name.starts_with(".tmp-")
                    || (name == INDEX
                        && store.root.read(INDEX).is_ok_and(|b| b == empty.as_slice()))
                    || (name == "blobs"
                        && store
                            .root
                            .read_dir("blobs")
                            .is_ok_and(|d| d.flatten().all(|e| e.file_name() == "sha256"))
                        && store.root.read_dir(BLOBS).is_ok_and(|d| {
                            d.flatten()
                                .all(|e| e.file_name().to_string_lossy().starts_with(".tmp-"))
                        }))
            };
            let foreign = store
                .root
                .entries()
                .map_err(io("cannot list store"))?
                .flatten()
                .any(|e| !left_by_init(&e.file_name().to_string_lossy()));
            if foreign {
                return Err(corrupt(format!(
                    "`{}` is not empty and holds no oci-layout: not a store",
                    path.display()
                )));
            }
            store
                .root
                .create_dir_all(BLOBS)
                .map_err(io("cannot create blobs"))?;
            store.write_atomic(INDEX, &empty)?;
            store.write_atomic(LAYOUT, br#"{"imageLayoutVersion":"1.0.0"}"#)?;
        }
        store.index()?;
        Ok(store)
    }

    /// Opens an existing store (an error when `path` holds no OCI layout).
    pub fn open(path: &Path) -> Result<Self, PromotionError> {
        let root = Dir::open_ambient_dir(path, ambient_authority())
            .map_err(io(format!("cannot open store `{}`", path.display())))?;
        if !root.exists(LAYOUT) {
            return Err(corrupt(format!(
                "`{}` is not a store (no oci-layout)",
                path.display()
            )));
        }
        Ok(Self {
            root,
            path: path.to_owned(),
            index_memo: std::sync::Mutex::default(),
        })
    }

    /// The store's path, as given.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Takes the exclusive writer lock (blocks until free).
    pub fn lock(&self) -> Result<StoreLock, PromotionError> {
        let mut opts = OpenOptions::new();
        opts.create(true).write(true).truncate(false);
        let file = self
            .root
            .open_with(LOCK_FILE, &opts)
            .map_err(io("cannot open store lock"))?
            .into_std();
        file.lock().map_err(io("cannot lock store"))?;
        Ok(StoreLock { _file: file })
    }

    /// Writes `bytes` to `name` atomically: temp file, fsync, rename, fsync of the directory.
    fn write_atomic(&self, name: &str, bytes: &[u8]) -> Result<(), PromotionError> {
        crate::atomic::write_atomic(&self.root, name, bytes, 0o644)
    }

    /// Stores a blob (idempotent) and returns its descriptor.
    pub fn put_blob(&self, media_type: &str, bytes: &[u8]) -> Result<Descriptor, PromotionError> {
        let d = descriptor(media_type, bytes)?;
        let digest = oci_digest(&d)?;
        let name = format!("{BLOBS}/{}", digest.hex());
        if self.root.exists(&name) {
            // Immutable: an existing blob must hold exactly these bytes.
            self.read_blob(&digest)?;
        } else {
            self.write_atomic(&name, bytes)?;
        }
        Ok(d)
    }

    /// Reads a blob and checks its digest (a mismatch is a tampered store).
    pub fn read_blob(&self, digest: &Digest) -> Result<Vec<u8>, PromotionError> {
        let mut bytes = Vec::new();
        self.root
            .open(format!("{BLOBS}/{}", digest.hex()))
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(io(format!("cannot read blob `{digest}`")))?;
        if Digest::of(&bytes) != *digest {
            return Err(corrupt(format!(
                "blob `{digest}` does not match its digest"
            )));
        }
        Ok(bytes)
    }

    /// The parsed `index.json`.
    pub fn index(&self) -> Result<ImageIndex, PromotionError> {
        // Read whole, then parse: a JSON reader over an unbuffered file costs one read(2) per
        // byte (seconds of system time for `verify` on a store of a thousand blobs).
        let bytes = self
            .root
            .read(INDEX)
            .map_err(io("cannot read index.json"))?;
        // The file is read every time (a writer may have replaced it); only the parse of
        // identical bytes is reused.
        let mut memo = self
            .index_memo
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some((seen, index)) = memo.as_ref()
            && *seen == bytes
        {
            return Ok(index.clone());
        }
        let index = ImageIndex::from_reader(bytes.as_slice())
            .map_err(|e| corrupt(format!("index.json: {e}")))?;
        *memo = Some((bytes, index.clone()));
        Ok(index)
    }

    fn write_index(&self, index: &ImageIndex) -> Result<(), PromotionError> {
        let bytes =
            canonical_json(index).map_err(|e| corrupt(format!("cannot encode index: {e}")))?;
        self.write_atomic(INDEX, &bytes)
    }

    /// Every candidate in the index, in index order.
    pub fn candidates(&self) -> Result<Vec<CandidateEntry>, PromotionError> {
        self.index()?
            .manifests()
            .iter()
            .filter_map(candidate_entry)
            .collect()
    }

    /// The candidate whose manifest digest or module digest is `digest` (the latest one when a
    /// module was submitted under several skill versions).
    pub fn find_candidate(&self, digest: &str) -> Result<Option<CandidateEntry>, PromotionError> {
        Ok(self
            .candidates()?
            .into_iter()
            .rev()
            .find(|c| c.manifest_digest == *digest || c.module_digest == *digest))
    }

    /// The manifest digests of artifacts whose subject is `manifest_digest`, with their index
    /// annotations, in index order.
    pub fn referrers(&self, manifest_digest: &Digest) -> Result<Vec<Referrer>, PromotionError> {
        self.index()?
            .manifests()
            .iter()
            .filter_map(|d| {
                let ann = d.annotations().clone().unwrap_or_default();
                let about = ann.get(ANN_SUBJECT).is_some_and(|s| manifest_digest == s);
                about.then(|| Ok((oci_digest(d)?, ann)))
            })
            .collect()
    }

    /// The receipts attached to a candidate manifest, in index order.
    pub fn receipts(&self, manifest_digest: &Digest) -> Result<Vec<Receipt>, PromotionError> {
        let mut out = Vec::new();
        for (digest, ann) in self.referrers(manifest_digest)? {
            if ann.get(ANN_KIND).map(String::as_str) != Some(KIND_RECEIPT) {
                continue;
            }
            let manifest = self.manifest(&digest)?;
            let layer = manifest
                .layers()
                .first()
                .ok_or_else(|| corrupt(format!("receipt `{digest}` has no layer")))?;
            let bytes = self.read_blob(&oci_digest(layer)?)?;
            let r: Receipt = serde_json::from_slice(&bytes)
                .map_err(|e| corrupt(format!("receipt `{digest}`: {e}")))?;
            out.push(r);
        }
        Ok(out)
    }

    /// Reads and parses a manifest blob.
    pub fn manifest(&self, digest: &Digest) -> Result<ImageManifest, PromotionError> {
        let bytes = self.read_blob(digest)?;
        ImageManifest::from_reader(bytes.as_slice())
            .map_err(|e| corrupt(format!("manifest `{digest}`: {e}")))
    }

    /// Sets the status annotation of a candidate's index entry (the manifest is immutable; the
    /// status is bookkeeping in `index.json`).
    pub fn set_status(
        &self,
        manifest_digest: &Digest,
        status: CandidateStatus,
    ) -> Result<(), PromotionError> {
        let _lock = self.lock()?;
        let mut index = self.index()?;
        let mut found = false;
        let mut manifests = index.manifests().clone();
        for d in manifests.iter_mut() {
            if *manifest_digest == d.digest().to_string() && is_candidate(d) {
                let mut ann = d.annotations().clone().unwrap_or_default();
                ann.insert(ANN_STATUS.to_owned(), status.as_str().to_owned());
                d.set_annotations(Some(ann));
                found = true;
            }
        }
        if !found {
            return Err(corrupt(format!("no candidate `{manifest_digest}`")));
        }
        index.set_manifests(manifests);
        self.write_index(&index)
    }

    /// Records a candidate module for `name@version` with `status`, and attaches `receipts`
    /// (each an artifact whose `subject` is the candidate manifest). One lock, one index write.
    ///
    /// The receipts are not signed: use [`Store::record_candidate_signed`] (as `submit` does)
    /// so that no state with unsigned receipts is ever visible.
    pub fn record_candidate(
        &self,
        module: &[u8],
        name: &str,
        version: &str,
        status: CandidateStatus,
        actor: &str,
        receipts: &[Receipt],
    ) -> Result<Recorded, PromotionError> {
        self.record_candidate_signed(module, name, version, status, actor, receipts, None)
    }

    /// [`Store::record_candidate`], and with `sign` also each receipt's attestation: `sign`
    /// gets the receipt and its blob digest and returns the DSSE envelope bytes, attached as a
    /// `attestation` artifact in the same index write as the receipt. A crash (SIGKILL, power
    /// loss) leaves either the old index or the new one with every receipt signed: never a
    /// receipt without its signature, which `verify` would rightly call tampering.
    #[allow(clippy::too_many_arguments)] // record_candidate's arguments plus the signer
    pub fn record_candidate_signed(
        &self,
        module: &[u8],
        name: &str,
        version: &str,
        status: CandidateStatus,
        actor: &str,
        receipts: &[Receipt],
        sign: Option<&Signer<'_>>,
    ) -> Result<Recorded, PromotionError> {
        self.record_candidate_with(module, name, version, status, actor, receipts, sign, &[])
    }

    /// [`Store::record_candidate_signed`] that also attaches `artifacts` (`(kind, media type,
    /// bytes)`, e.g. the signed submission) in the same index write.
    #[allow(
        clippy::too_many_arguments,
        reason = "one atomic write of everything a submit records"
    )]
    pub fn record_candidate_with(
        &self,
        module: &[u8],
        name: &str,
        version: &str,
        status: CandidateStatus,
        actor: &str,
        receipts: &[Receipt],
        sign: Option<&Signer<'_>>,
        artifacts: &[(&str, &str, &[u8])],
    ) -> Result<Recorded, PromotionError> {
        let _lock = self.lock()?;
        let mut index = self.index()?;
        let module_digest = Digest::of(module);
        let existing = index
            .manifests()
            .iter()
            .filter_map(candidate_entry)
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .find(|c| {
                c.module_digest == module_digest
                    && c.skill_name == name
                    && c.skill_version == version
            });
        let existed = existing.is_some();
        let candidate_desc = match &existing {
            Some(c) => index
                .manifests()
                .iter()
                .find(|d| c.manifest_digest == d.digest().to_string())
                .cloned()
                .ok_or_else(|| corrupt("index changed under the lock"))?,
            None => self.write_candidate_manifest(module, name, version, actor)?,
        };
        let manifest_digest = oci_digest(&candidate_desc)?;
        let reference = reference(name, version, &module_digest);
        let module_digest_text = module_digest.to_string();
        let mut entry = Descriptor::new(
            MediaType::ImageManifest,
            candidate_desc.size(),
            candidate_desc.digest().clone(),
        );
        entry.set_artifact_type(Some(MediaType::from(WASM_CONFIG_MEDIA_TYPE)));
        let ann: HashMap<String, String> = [
            (ANN_REF_NAME, reference.as_str()),
            (ANN_KIND, KIND_CANDIDATE),
            (ANN_SKILL_NAME, name),
            (ANN_SKILL_VERSION, version),
            (ANN_MODULE_DIGEST, module_digest_text.as_str()),
            (ANN_STATUS, status.as_str()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect();
        entry.set_annotations(Some(ann));
        let mut manifests: Vec<Descriptor> = index
            .manifests()
            .iter()
            .filter(|d| manifest_digest != d.digest().to_string())
            .cloned()
            .collect();
        manifests.push(entry.clone());
        let mut receipt_digests = Vec::new();
        for r in receipts {
            let bytes = r
                .to_bytes()
                .map_err(|e| corrupt(format!("cannot encode receipt: {e}")))?;
            let extra = [
                (ANN_KIND, KIND_RECEIPT),
                (ANN_GATE, r.gate.name.as_str()),
                (ANN_VERDICT, r.verdict.as_str()),
            ];
            let d = self.write_artifact(&entry, RECEIPT_MEDIA_TYPE, &bytes, &extra, &r.ended_at)?;
            receipt_digests.push(oci_digest(&d)?);
            manifests.push(d);
            if let Some(sign) = sign {
                let envelope = sign(r, &Digest::of(&bytes))?;
                let a = self.write_artifact(
                    &entry,
                    DSSE_MEDIA_TYPE,
                    &envelope,
                    &[(ANN_KIND, KIND_ATTESTATION)],
                    &now(),
                )?;
                manifests.push(a);
            }
        }
        for (kind, media_type, bytes) in artifacts {
            let a = self.write_artifact(&entry, media_type, bytes, &[(ANN_KIND, kind)], &now())?;
            manifests.push(a);
        }
        index.set_manifests(manifests);
        self.write_index(&index)?;
        Ok(Recorded {
            candidate: CandidateEntry {
                manifest_digest,
                module_digest,
                skill_name: name.to_owned(),
                skill_version: version.to_owned(),
                status,
                reference,
            },
            receipts: receipt_digests,
            existed,
        })
    }

    /// Attaches an artifact (e.g. a signed attestation) to a candidate manifest and lists it in
    /// the index. `kind` becomes the `dev.airlock.kind` annotation.
    pub fn attach(
        &self,
        manifest_digest: &Digest,
        kind: &str,
        artifact_type: &str,
        bytes: &[u8],
    ) -> Result<Digest, PromotionError> {
        let _lock = self.lock()?;
        let mut index = self.index()?;
        let subject = index
            .manifests()
            .iter()
            .find(|d| *manifest_digest == d.digest().to_string())
            .cloned()
            .ok_or_else(|| corrupt(format!("no manifest `{manifest_digest}` in the index")))?;
        let d = self.write_artifact(&subject, artifact_type, bytes, &[(ANN_KIND, kind)], &now())?;
        let digest = oci_digest(&d)?;
        let mut manifests = index.manifests().clone();
        manifests.push(d);
        index.set_manifests(manifests);
        self.write_index(&index)?;
        Ok(digest)
    }

    /// Writes an artifact manifest (empty config, one layer) whose subject is `subject` and
    /// returns its index descriptor.
    fn write_artifact(
        &self,
        subject: &Descriptor,
        artifact_type: &str,
        bytes: &[u8],
        extra: &[(&str, &str)],
        created: &str,
    ) -> Result<Descriptor, PromotionError> {
        let layer = self.put_blob(artifact_type, bytes)?;
        let config = self.put_blob(EMPTY_MEDIA_TYPE, EMPTY_JSON)?;
        let mut subject_desc = Descriptor::new(
            MediaType::ImageManifest,
            subject.size(),
            subject.digest().clone(),
        );
        subject_desc.set_artifact_type(subject.artifact_type().clone());
        let mut ann: HashMap<String, String> = HashMap::new();
        ann.insert(
            "org.opencontainers.image.created".to_owned(),
            created.to_owned(),
        );
        let manifest = manifest_value(
            &config,
            &[layer],
            Some(artifact_type),
            Some(&subject_desc),
            &ann,
        )?;
        let d = self.put_blob(MediaType::ImageManifest.to_string().as_str(), &manifest)?;
        let mut entry = Descriptor::new(MediaType::ImageManifest, d.size(), d.digest().clone());
        entry.set_artifact_type(Some(MediaType::from(artifact_type)));
        let mut index_ann: HashMap<String, String> = extra
            .iter()
            .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
            .collect();
        index_ann.insert(ANN_SUBJECT.to_owned(), subject.digest().to_string());
        entry.set_annotations(Some(index_ann));
        Ok(entry)
    }

    /// Writes the candidate's config, layer and manifest blobs; returns the manifest descriptor.
    fn write_candidate_manifest(
        &self,
        module: &[u8],
        name: &str,
        version: &str,
        actor: &str,
    ) -> Result<Descriptor, PromotionError> {
        let created = now();
        let mut layer = self.put_blob(WASM_LAYER_MEDIA_TYPE, module)?;
        let mut layer_ann = HashMap::new();
        layer_ann.insert(
            "org.opencontainers.image.title".to_owned(),
            format!("{name}.wasm"),
        );
        layer.set_annotations(Some(layer_ann));
        let config = serde_json::json!({
            "created": created,
            "author": actor,
            "architecture": "wasm",
            "os": "wasip1",
            "layerDigests": [layer.digest().to_string()],
        });
        let config_bytes = canonical_json(&config).map_err(|e| corrupt(format!("config: {e}")))?;
        let config = self.put_blob(WASM_CONFIG_MEDIA_TYPE, &config_bytes)?;
        let ann: HashMap<String, String> = [
            ("org.opencontainers.image.created", created.as_str()),
            ("org.opencontainers.image.title", name),
            ("org.opencontainers.image.version", version),
            (
                "org.opencontainers.image.description",
                "airlock candidate planner module",
            ),
            ("org.opencontainers.image.authors", actor),
            (ANN_SKILL_NAME, name),
            (ANN_SKILL_VERSION, version),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v.to_owned()))
        .collect();
        let manifest = manifest_value(&config, &[layer], None, None, &ann)?;
        let d = self.put_blob(MediaType::ImageManifest.to_string().as_str(), &manifest)?;
        let mut out = Descriptor::new(MediaType::ImageManifest, d.size(), d.digest().clone());
        out.set_artifact_type(Some(MediaType::from(WASM_CONFIG_MEDIA_TYPE)));
        Ok(out)
    }
}

fn empty_index() -> serde_json::Value {
    serde_json::json!({
        "schemaVersion": 2,
        "mediaType": "application/vnd.oci.image.index.v1+json",
        "manifests": [],
    })
}

fn manifest_value(
    config: &Descriptor,
    layers: &[Descriptor],
    artifact_type: Option<&str>,
    subject: Option<&Descriptor>,
    annotations: &HashMap<String, String>,
) -> Result<Vec<u8>, PromotionError> {
    let mut m = serde_json::json!({
        "schemaVersion": 2,
        "mediaType": "application/vnd.oci.image.manifest.v1+json",
        "config": config,
        "layers": layers,
        "annotations": annotations,
    });
    if let Some(obj) = m.as_object_mut() {
        if let Some(t) = artifact_type {
            obj.insert("artifactType".to_owned(), serde_json::json!(t));
        }
        if let Some(s) = subject {
            obj.insert(
                "subject".to_owned(),
                serde_json::to_value(s).map_err(|e| corrupt(format!("subject: {e}")))?,
            );
        }
    }
    // Round-trip through the OCI type so what is written is a valid image manifest.
    let parsed: ImageManifest = serde_json::from_value(m.clone())
        .map_err(|e| corrupt(format!("manifest does not follow the OCI spec: {e}")))?;
    canonical_json(&parsed).map_err(|e| corrupt(format!("manifest: {e}")))
}

/// Whether an index entry is a candidate's.
fn is_candidate(d: &Descriptor) -> bool {
    d.annotations()
        .as_ref()
        .and_then(|ann| ann.get(ANN_KIND))
        .is_some_and(|k| k == KIND_CANDIDATE)
}

/// The candidate of an index entry (`None` when the entry is another artifact); a status that
/// is not a [`CandidateStatus`] is a store error naming the entry.
fn candidate_entry(d: &Descriptor) -> Option<Result<CandidateEntry, PromotionError>> {
    let ann = d.annotations().as_ref().filter(|_| is_candidate(d))?;
    let get = |k: &str| ann.get(k).cloned().unwrap_or_default();
    let manifest_digest = match oci_digest(d) {
        Ok(m) => m,
        Err(e) => return Some(Err(e)),
    };
    let raw = get(ANN_STATUS);
    let Ok(status) = raw.parse::<CandidateStatus>() else {
        let e = UnknownStatus(crate::sanitize::line(&raw).into_owned());
        return Some(Err(corrupt(format!(
            "index.json: candidate `{manifest_digest}`: {e}"
        ))));
    };
    let raw = get(ANN_MODULE_DIGEST);
    let module_digest = match raw.parse::<Digest>() {
        Ok(m) => m,
        Err(e) => {
            return Some(Err(corrupt(format!(
                "index.json: candidate `{manifest_digest}`: module digest `{}`: {e}",
                crate::sanitize::line(&raw)
            ))));
        }
    };
    Some(Ok(CandidateEntry {
        manifest_digest,
        module_digest,
        skill_name: get(ANN_SKILL_NAME),
        skill_version: get(ANN_SKILL_VERSION),
        status,
        reference: get(ANN_REF_NAME),
    }))
}

/// The reference name of a candidate (`oci:STORE:REF`): the skill name with `_` as `-` (OCI
/// reference names have no `_`), the version and 12 hex digits of the module digest.
pub fn reference(name: &str, version: &str, module_digest: &Digest) -> String {
    let short: String = module_digest.hex().chars().take(12).collect();
    format!("{}-{version}-{short}", name.replace('_', "-"))
}
