//! The viewer draws frames people can read, and the exporters write files that decode.

use std::fs::File;

use egodrive_shared::Class;
use egodrive_sim::export::{GifRecorder, write_png};
use egodrive_sim::viewer::{ACCEPTED, EGO, FRAME_HEIGHT, FRAME_WIDTH, draw_frame, palette};
use egodrive_sim::{BaselineDriver, SimConfig, VecEnv};

fn out_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("egodrive-sim-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn a_frame_shows_the_car_its_accepted_plan_and_its_camera_image() {
    let mut env = VecEnv::new(SimConfig { agents: 2, ..SimConfig::default() }).unwrap();
    env.reset(1);
    let mut driver = BaselineDriver::default();
    for _ in 0..3 {
        let commands = driver.commands(&env);
        env.step(&commands).unwrap();
    }
    let canvas = draw_frame(env.world(), 0, &env.observations()[0].image);
    assert_eq!((canvas.width, canvas.height), (FRAME_WIDTH, FRAME_HEIGHT));
    let count = |c: u8| canvas.pixels.iter().filter(|p| **p == c).count();
    assert!(count(EGO) > 30, "the focused car is drawn");
    assert!(count(ACCEPTED) > 30, "its accepted trajectory is drawn");
    for class in [Class::Road, Class::RoadLine, Class::Shoulder, Class::Terrain, Class::Sky] {
        assert!(count(class as u8) > 100, "{class:?} is drawn");
    }
    // The camera image sits 4× enlarged at the top right.
    let obs = &env.observations()[0].image;
    let expected = obs.class(83, 0).unwrap() as u8;
    assert_eq!(canvas.pixels[(83 * 4 + 1) * FRAME_WIDTH + 336 + 1], expected);
    assert_eq!(palette()[Class::Car as usize], Class::Car.color());
}

#[test]
fn png_and_gif_files_decode_to_the_drawn_frames() {
    let dir = out_dir("export");
    let mut env = VecEnv::new(SimConfig { agents: 1, ..SimConfig::default() }).unwrap();
    env.reset(2);
    let mut driver = BaselineDriver::default();
    let gif_path = dir.join("episode.gif");
    let mut gif = GifRecorder::create(&gif_path, FRAME_WIDTH, FRAME_HEIGHT).unwrap();
    let mut last = None;
    for _ in 0..4 {
        let canvas = draw_frame(env.world(), 0, &env.observations()[0].image);
        gif.add(&canvas, 10).unwrap();
        last = Some(canvas);
        let commands = driver.commands(&env);
        env.step(&commands).unwrap();
    }
    drop(gif);
    let last = last.unwrap();
    let png_path = dir.join("frame.png");
    write_png(&png_path, &last).unwrap();

    let decoder = png::Decoder::new(std::io::BufReader::new(File::open(&png_path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width as usize, info.height as usize), (FRAME_WIDTH, FRAME_HEIGHT));
    assert_eq!(&buf[..info.buffer_size()], &last.pixels[..]);

    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let mut decoder = options.read_info(File::open(&gif_path).unwrap()).unwrap();
    let mut frames = 0;
    let mut final_frame = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        frames += 1;
        final_frame = frame.buffer.to_vec();
    }
    assert_eq!(frames, 4);
    assert_eq!(final_frame, last.pixels);
    std::fs::remove_dir_all(&dir).unwrap();
}
