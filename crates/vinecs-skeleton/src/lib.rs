//! DOF skeletons for vinecs: forward kinematics, skinning, pose features and
//! the Skeletool and BVH file formats.
