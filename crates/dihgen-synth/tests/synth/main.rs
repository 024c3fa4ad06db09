//! Motion capture, characters, retargeting, skinning, pose selection and labels on real assets.

mod bvh;
mod bvh_conventions;
mod character;
mod label;
mod library;
mod pose_select;
mod retarget;
mod skin;
