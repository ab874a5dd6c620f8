#include "speculum/calibration/calibrate.h"

#include "speculum/calibration/dome_fit.h"
#include "speculum/calibration/dome_projection.h"
#include "speculum/calibration/structured_light.h"
#include "speculum/calibration/wall_sim.h"
#include "speculum/calibration/warp_lut.h"

#include "speculum/common/image.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>

namespace speculum::calibration {

namespace {

// Table entry (tile uv of frustum `from`) -> the same line of sight in frustum `to`'s uv.
// Both frusta share the eye, so this is exact up to rounding.
bool reproject(const Frustum& from, const Frustum& to, const float* in, float* out) {
    const glm::dmat4 unproject = glm::inverse(from.projection * from.view);
    glm::dvec4 far = unproject * glm::dvec4(2.0 * in[0] - 1.0, 1.0 - 2.0 * in[1], 1.0, 1.0);
    glm::dvec4 clip = to.projection * to.view * glm::dvec4(glm::dvec3(far) / far.w, 1.0);
    if (!(clip.w > 0.0)) {
        return false;
    }
    out[0] = static_cast<float>(0.5 * (clip.x / clip.w + 1.0));
    out[1] = static_cast<float>(0.5 * (1.0 - clip.y / clip.w));
    return out[0] >= 0.0f && out[0] <= 1.0f && out[1] >= 0.0f && out[1] <= 1.0f;
}

WarpLut inFrustum(const WarpLut& lut, const Frustum& from, const Frustum& to) {
    WarpLut out = lut;
    for (int y = 0; y < lut.height; ++y) {
        for (int x = 0; x < lut.width; ++x) {
            const float* in = lut.at(x, y);
            float* o = out.at(x, y);
            if (!(in[2] > 0.0f) || std::isnan(in[0]) || std::isnan(in[1]) ||
                !reproject(from, to, in, o)) {
                o[0] = o[1] = std::nanf("");
                o[2] = 0.0f;
            }
        }
    }
    return out;
}

void compare(const WarpLut& a, const WarpLut& truth, long& n, double& rms, double& maxErr) {
    double sum = 0.0;
    n = 0;
    maxErr = 0.0;
    for (int y = 0; y < a.height; ++y) {
        for (int x = 0; x < a.width; ++x) {
            const float* p = a.at(x, y);
            const float* t = truth.at(x, y);
            if (!(p[2] > 0.0f && t[2] > 0.0f)) {
                continue;
            }
            double dx = (double(p[0]) - t[0]) * a.width;
            double dy = (double(p[1]) - t[1]) * a.height;
            double e = std::sqrt(dx * dx + dy * dy);
            sum += e * e;
            maxErr = std::max(maxErr, e);
            ++n;
        }
    }
    rms = n ? std::sqrt(sum / static_cast<double>(n)) : 0.0;
}

// Bilinear lookup of a table at a (true) projector pixel; false where any tap is unconfident.
bool sampleTable(const WarpLut& lut, const glm::dvec2& pixel, glm::dvec2& uv) {
    int x0 = static_cast<int>(std::floor(pixel.x));
    int y0 = static_cast<int>(std::floor(pixel.y));
    if (x0 < 0 || y0 < 0 || x0 + 1 >= lut.width || y0 + 1 >= lut.height) {
        return false;
    }
    double fx = pixel.x - x0, fy = pixel.y - y0;
    uv = glm::dvec2(0.0);
    for (int j = 0; j < 2; ++j) {
        for (int i = 0; i < 2; ++i) {
            const float* t = lut.at(x0 + i, y0 + j);
            if (!(t[2] > 0.0f)) {
                return false;
            }
            double w = (i ? fx : 1.0 - fx) * (j ? fy : 1.0 - fy);
            uv += w * glm::dvec2(t[0], t[1]);
        }
    }
    return true;
}

// Line of sight from the eye for a table's tile uv in `frustum`.
glm::dvec3 sightOf(const Frustum& frustum, const glm::dvec2& uv) {
    glm::dvec4 far = glm::inverse(frustum.projection * frustum.view) *
                     glm::dvec4(2.0 * uv.x - 1.0, 1.0 - 2.0 * uv.y, 1.0, 1.0);
    return glm::normalize(glm::dvec3(far) / far.w - frustum.eyeWorld);
}

// Test content on the sphere of directions from the eye: grid lines every 5 degrees of
// azimuth and elevation, 1 degree wide with smooth edges, so projectors of any resolution here
// can show them and the comparison measures alignment rather than aliasing.
float gridContent(const glm::dvec3& dir) {
    constexpr double kStepDeg = 5.0;
    constexpr double kLineDeg = 1.0;
    double az = std::atan2(dir.x, -dir.z) * 180.0 / M_PI;
    double el = std::asin(std::clamp(dir.y, -1.0, 1.0)) * 180.0 / M_PI;
    auto line = [&](double a) {
        double d = std::abs(a / kStepDeg - std::round(a / kStepDeg)) * kStepDeg;
        double t = std::clamp(1.0 - d / kLineDeg, 0.0, 1.0);
        return t * t * (3.0 - 2.0 * t);
    };
    double v = std::max(line(az) * std::cos(el * M_PI / 180.0) + 0.0, line(el));
    return static_cast<float>(40.0 + 180.0 * std::clamp(v, 0.0, 1.0));
}

ImageRGBA8 toImage(const GreyImage& g, double scale) {
    ImageRGBA8 out{g.width, g.height, std::vector<std::uint8_t>(g.pixels.size() * 4, 255)};
    for (size_t i = 0; i < g.pixels.size(); ++i) {
        auto v = static_cast<std::uint8_t>(std::clamp(g.pixels[i] * scale, 0.0, 255.0));
        out.pixels[i * 4] = out.pixels[i * 4 + 1] = out.pixels[i * 4 + 2] = v;
    }
    return out;
}

} // namespace

std::string CalibrationReport::table() const {
    std::ostringstream out;
    out << "simulated effects: ";
    for (size_t i = 0; i < effects.size(); ++i) {
        out << (i ? ", " : "") << effects[i];
    }
    out << (effects.empty() ? "none" : "") << "\n";
    out << "projector | correspondences | fit RMS px | calibrated warp RMS / max px | "
           "nominal warp RMS / max px | compared px\n";
    out << std::fixed;
    for (const ProjectorReport& p : projectors) {
        out << std::setw(9) << p.id << " | " << std::setw(15) << p.correspondences << " | "
            << std::setprecision(3) << std::setw(10) << p.fitRmsPx << " | " << std::setw(10)
            << p.warpRmsPx << " / " << std::setw(8) << p.warpMaxPx << "       | " << std::setw(9)
            << p.nominalRmsPx << " / " << std::setw(8) << p.nominalMaxPx << "     | "
            << p.comparedPixels << "\n";
    }
    out << std::setprecision(3) << "misregistration where projectors overlap (" << overlapSamples
        << " camera pixels): calibrated RMS " << misregistrationRmsPx << " / max "
        << misregistrationMaxPx << " px, nominal RMS " << nominalMisregistrationRmsPx << " / max "
        << nominalMisregistrationMaxPx << " px\n";
    if (viewPixels > 0) {
        out << "eye view of a 5-degree grid vs reference (" << viewPixels
            << " camera pixels lit by one projector): mean |error| nominal " << viewErrorNominalDn
            << " DN, calibrated " << viewErrorCalibratedDn << " DN\n";
    }
    return out.str();
}

Expected<CalibrationReport> calibrateSimulatedRig(const CalibrateOptions& options) {
    auto say = [&](const std::string& s) {
        if (options.progress) {
            options.progress(s);
        }
    };
    auto loaded = loadWallConfig(options.wallFile);
    if (!loaded) {
        return loaded.error();
    }
    WallConfig wall =
        options.scaleDivisor > 1 ? loaded->scaledDown(options.scaleDivisor) : loaded.value();
    if (wall.screenType != ScreenType::Dome) {
        return makeError("calibrateSimulatedRig: wall '" + options.wallFile.string() +
                         "' is not a dome (screen.type)");
    }
    auto rig = loadRig(options.rigFile, wall);
    if (!rig) {
        return rig.error();
    }
    std::error_code ec;
    std::filesystem::create_directories(options.outDir, ec);
    if (ec) {
        return makeError("calibrateSimulatedRig: cannot create '" + options.outDir.string() +
                         "': " + ec.message());
    }
    CalibrationReport report;
    report.effects = rig->effects.enabled();
    say("building the simulated rig's camera mapping");
    const SimMapping mapping = buildSimMapping(rig.value());
    PatternConfig patterns{wall.tileWidth, wall.tileHeight, options.phasePeriod,
                           options.phaseSteps};
    auto frames = generatePatterns(patterns);
    if (!frames) {
        return frames.error();
    }
    // Patterns go out at 80 % so a white frame stays below the camera's saturation even where
    // two projectors' light adds up and vignetting is mild; the decoder flags saturated pixels
    // and they would otherwise be most of the dome.
    constexpr float kPatternLevel = 0.8f;
    for (GreyImage& f : frames.value()) {
        for (float& v : f.pixels) {
            v *= kPatternLevel;
        }
    }
    const int n = wall.nodeCount();
    std::vector<WarpLut> calibratedTables(static_cast<size_t>(n)),
        nominalTables(static_cast<size_t>(n));
    std::vector<Frustum> nominalFrusta(static_cast<size_t>(n));
    GreyImage black{wall.tileWidth, wall.tileHeight,
                    std::vector<float>(static_cast<size_t>(wall.tileWidth) * wall.tileHeight)};
    for (int id = 0; id < n; ++id) {
        std::vector<GreyImage> captures;
        std::vector<GreyImage> images(static_cast<size_t>(n), black);
        for (size_t k = 0; k < frames->size(); ++k) {
            images[static_cast<size_t>(id)] = (*frames)[k];
            captures.push_back(
                renderCameraView(rig.value(), mapping, images, id * 1000 + static_cast<int>(k)));
            if ((k + 1) % 10 == 0 || k + 1 == frames->size()) {
                say("projector " + std::to_string(id) + ": captured " + std::to_string(k + 1) +
                    "/" + std::to_string(frames->size()) + " patterns");
            }
        }
        auto decoded = decodeStructuredLight(patterns, captures);
        if (!decoded) {
            return decoded.error();
        }
        std::vector<DomeCorrespondence> corrs;
        for (size_t c = 0; c < decoded->pixels.size(); ++c) {
            const auto& d = decoded->pixels[c];
            const glm::dvec3& dome = mapping.domePoints[c];
            if (d.flag != CorrespondenceFlag::Valid || !std::isfinite(dome.x)) {
                continue;
            }
            // The decoder's pixel i spans [i, i + 1); the models put pixel centres at integers.
            corrs.push_back({d.projector - glm::dvec2(0.5), dome, double(d.confidence)});
        }
        say("projector " + std::to_string(id) + ": " + std::to_string(corrs.size()) +
            " correspondences, fitting");
        auto fit = fitDomeWarp(wall, id, corrs, rig->nominalProjectors[static_cast<size_t>(id)]);
        if (!fit) {
            return makeError("calibrateSimulatedRig: projector " + std::to_string(id) + ": " +
                             fit.error().message);
        }
        auto nominal = nominalDomeProjection(wall, id);
        auto truth = domeProjection(wall, id, rig->trueProjectors[static_cast<size_t>(id)]);
        if (!nominal || !truth) {
            return makeError("calibrateSimulatedRig: projector " + std::to_string(id) +
                             " misses the dome");
        }
        // The node renders with the nominal frustum: express every table in it.
        WarpLut calibrated = inFrustum(fit->warp, fit->rigFrustum, nominal->rigFrustum);
        WarpLut trueTable = inFrustum(truth->warp, truth->rigFrustum, nominal->rigFrustum);
        ProjectorReport r;
        r.id = id;
        r.correspondences = static_cast<long>(corrs.size());
        r.fitRmsPx = fit->rmsPx;
        compare(calibrated, trueTable, r.comparedPixels, r.warpRmsPx, r.warpMaxPx);
        long nominalCompared = 0;
        compare(nominal->warp, trueTable, nominalCompared, r.nominalRmsPx, r.nominalMaxPx);
        calibratedTables[static_cast<size_t>(id)] = calibrated;
        nominalTables[static_cast<size_t>(id)] = nominal->warp;
        nominalFrusta[static_cast<size_t>(id)] = nominal->rigFrustum;
        r.table = options.outDir / ("node" + std::to_string(id) + ".pfm");
        if (auto s = writePfm(calibrated, r.table); !s) {
            return s.error();
        }
        say("projector " + std::to_string(id) + ": warp error " + std::to_string(r.warpRmsPx) +
            " px RMS (nominal " + std::to_string(r.nominalRmsPx) + ")");
        report.projectors.push_back(r);
        wall.projectors.resize(static_cast<size_t>(n));
        wall.projectors[static_cast<size_t>(id)].id = id;
        wall.projectors[static_cast<size_t>(id)].calibration = r.table.filename().string();
    }
    // Misregistration: at a dome point lit by projectors a and b, each shows the image content
    // its table fetches for the pixel that truly lights the point; the angle between those two
    // lines of sight, in units of a projector pixel's angle, is how far apart the two images
    // are there.
    const double pixelAngle =
        1.0 / rig->nominalProjectors.front().intrinsics().fx; // radians per px at the centre
    double sum = 0.0, sumNominal = 0.0;
    for (size_t c = 0; c + 1 < mapping.tapStart.size(); ++c) {
        const std::uint32_t begin = mapping.tapStart[c], end = mapping.tapStart[c + 1];
        for (std::uint32_t a = begin; a < end; ++a) {
            for (std::uint32_t b = a + 1; b < end; ++b) {
                const auto& ta = mapping.taps[a];
                const auto& tb = mapping.taps[b];
                const auto ia = static_cast<size_t>(ta.projector);
                const auto ib = static_cast<size_t>(tb.projector);
                glm::dvec2 uva, uvb, nua, nub;
                if (!sampleTable(calibratedTables[ia], ta.pixel, uva) ||
                    !sampleTable(calibratedTables[ib], tb.pixel, uvb) ||
                    !sampleTable(nominalTables[ia], ta.pixel, nua) ||
                    !sampleTable(nominalTables[ib], tb.pixel, nub)) {
                    continue;
                }
                auto angle = [](const glm::dvec3& u, const glm::dvec3& v) {
                    return std::atan2(glm::length(glm::cross(u, v)), glm::dot(u, v));
                };
                double e = angle(sightOf(nominalFrusta[ia], uva), sightOf(nominalFrusta[ib], uvb)) /
                           pixelAngle;
                double en =
                    angle(sightOf(nominalFrusta[ia], nua), sightOf(nominalFrusta[ib], nub)) /
                    pixelAngle;
                sum += e * e;
                sumNominal += en * en;
                report.misregistrationMaxPx = std::max(report.misregistrationMaxPx, e);
                report.nominalMisregistrationMaxPx =
                    std::max(report.nominalMisregistrationMaxPx, en);
                ++report.overlapSamples;
            }
        }
    }
    if (report.overlapSamples > 0) {
        report.misregistrationRmsPx = std::sqrt(sum / static_cast<double>(report.overlapSamples));
        report.nominalMisregistrationRmsPx =
            std::sqrt(sumNominal / static_cast<double>(report.overlapSamples));
    }
    if (options.writeViews) {
        say("rendering the eye's view of a test grid through nominal and calibrated warps");
        const glm::dvec3 eye = wall.eye;
        auto projectorImages = [&](const std::vector<WarpLut>& tables) {
            std::vector<GreyImage> images(static_cast<size_t>(n), black);
            for (int id = 0; id < n; ++id) {
                const WarpLut& t = tables[static_cast<size_t>(id)];
                GreyImage& img = images[static_cast<size_t>(id)];
                for (int y = 0; y < t.height; ++y) {
                    for (int x = 0; x < t.width; ++x) {
                        const float* e = t.at(x, y);
                        if (e[2] > 0.0f) {
                            img.pixels[static_cast<size_t>(y) * t.width + x] =
                                e[2] * gridContent(sightOf(nominalFrusta[static_cast<size_t>(id)],
                                                           glm::dvec2(e[0], e[1])));
                        }
                    }
                }
            }
            return images;
        };
        GreyImage nominalView =
            renderCameraView(rig.value(), mapping, projectorImages(nominalTables));
        GreyImage calibratedView =
            renderCameraView(rig.value(), mapping, projectorImages(calibratedTables));
        GreyImage reference = nominalView, errNominal = nominalView, errCalibrated = nominalView;
        double sumN = 0.0, sumC = 0.0;
        for (size_t c = 0; c < reference.pixels.size(); ++c) {
            const glm::dvec3& p = mapping.domePoints[c];
            const bool single = c + 1 < mapping.tapStart.size() &&
                                mapping.tapStart[c + 1] - mapping.tapStart[c] == 1;
            reference.pixels[c] = std::isfinite(p.x) ? gridContent(glm::normalize(p - eye)) : 0.0f;
            errNominal.pixels[c] = errCalibrated.pixels[c] = 0.0f;
            if (!single) {
                continue; // overlaps add up until blend maps exist: compared where one lights
            }
            float en = std::abs(nominalView.pixels[c] - reference.pixels[c]);
            float ecal = std::abs(calibratedView.pixels[c] - reference.pixels[c]);
            errNominal.pixels[c] = en;
            errCalibrated.pixels[c] = ecal;
            sumN += en;
            sumC += ecal;
            ++report.viewPixels;
        }
        if (report.viewPixels > 0) {
            report.viewErrorNominalDn = sumN / static_cast<double>(report.viewPixels);
            report.viewErrorCalibratedDn = sumC / static_cast<double>(report.viewPixels);
        }
        const std::pair<const char*, const GreyImage*> images[] = {
            {"view-reference.png", &reference},
            {"view-nominal.png", &nominalView},
            {"view-calibrated.png", &calibratedView}};
        for (const auto& [name, img] : images) {
            if (auto st = writeImage(toImage(*img, 1.0), options.outDir / name); !st) {
                return st.error();
            }
        }
        // Errors amplified x4 so a one-pixel misalignment of a grid line is visible.
        for (const auto& [name, img] : {std::pair{"error-nominal.png", &errNominal},
                                        std::pair{"error-calibrated.png", &errCalibrated}}) {
            if (auto st = writeImage(toImage(*img, 4.0), options.outDir / name); !st) {
                return st.error();
            }
        }
    }
    // A wall config naming the tables (next to them), ready for speculum-master / -node.
    report.wallFile = options.outDir / "calibrated-wall.toml";
    wall.cluster.secretFile =
        std::filesystem::absolute(loaded->resolve(loaded->cluster.secretFile));
    std::ofstream(report.wallFile) << wallConfigToToml(wall);
    std::ofstream(options.outDir / "report.txt") << report.table();
    return report;
}

} // namespace speculum::calibration
