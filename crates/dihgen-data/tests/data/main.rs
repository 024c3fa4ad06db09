//! The data path on real rendered bodies and real depth backgrounds.

mod background;
mod inpaint;
mod parts;
mod pipeline;
