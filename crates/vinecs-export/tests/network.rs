//! Network export: safetensors copied, tensor table read from the header, the
//! description round-trips through `network.json`.

use vinecs_export::export_network;
use vinecs_export::network::{
    Activation, InputBlock, NetworkDescription, NetworkSpec, Output, PoseFeatures,
    positional_encoding,
};

fn fake_safetensors(path: &std::path::Path) {
    let header = br#"{"layers.0.weight_v":{"dtype":"F32","shape":[4,2],"data_offsets":[0,32]},"__metadata__":{"a":"b"}}"#;
    let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
    bytes.extend_from_slice(header);
    bytes.extend_from_slice(&[0u8; 32]);
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn export_and_read_back() {
    let dir = vinecs_testkit::scratch("export-network");
    let src = dir.join("ckpt.safetensors");
    fake_safetensors(&src);
    let pe = positional_encoding("x_bar", 3, 6, true);
    assert_eq!(pe.size(), 39);
    let desc = NetworkDescription {
        format: String::new(),
        version: 0,
        pose_features: PoseFeatures {
            size: 2,
            names: vec!["a".into(), "b".into()],
            definition: "test".into(),
        },
        networks: vec![NetworkSpec {
            name: "SkinNet".into(),
            checkpoint: "skinnet.safetensors".into(),
            inputs: vec![
                pe,
                InputBlock::Raw {
                    name: "pose_features".into(),
                    size: 2,
                },
            ],
            hidden: vec![256, 256, 128, 256, 256],
            skip_inputs: vec![3],
            activation: Activation::Softplus { beta: 100.0 },
            weight_norm: true,
            output: Output {
                size: 4,
                activation: "softmax".into(),
                labels: vec![],
            },
            tensors: Default::default(),
            tensor_naming: "layers.{i}.weight_v".into(),
        }],
    };
    let out = export_network(&desc, std::slice::from_ref(&src), &dir.join("out")).unwrap();
    assert_eq!(
        std::fs::read(&out.checkpoints[0]).unwrap(),
        std::fs::read(&src).unwrap()
    );
    let back: NetworkDescription =
        serde_json::from_slice(&std::fs::read(&out.description).unwrap()).unwrap();
    assert_eq!(back.format, "vinecs-network");
    assert_eq!(back.version, 1);
    let t = &back.networks[0].tensors["layers.0.weight_v"];
    assert_eq!(
        (t.dtype.as_str(), t.shape.as_slice()),
        ("F32", &[4usize, 2][..])
    );
    assert_eq!(back.networks[0].tensors.len(), 1);
    // A bad file is an error, not a panic.
    std::fs::write(&src, b"xx").unwrap();
    assert!(export_network(&desc, &[src], &dir.join("out2")).is_err());
}
