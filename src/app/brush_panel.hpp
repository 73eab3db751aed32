// The brush dock: the parameters of the next stroke (or of the selected stroke, which then
// changes as they are edited), as in the paper's interface (length, root and
// tip colour, density, flatness) plus thickness, randomness, clumping, curl and how much colour
// comes from the photo; the brush radius; presets (a few shipped in resources/presets, and the
// artist's own, saved as JSON).
#pragma once

#include <QWidget>

#include "pelt/document.hpp"
#include "pelt/parameters.hpp"

class QComboBox;
class QDoubleSpinBox;
class QGridLayout;
class QGroupBox;
class QPushButton;
class QSlider;

namespace pelt::app {

class PaintSession;

// A brush preset: a name, a radius and the hair parameters.
struct BrushPreset {
    QString name;
    float radius = 16.0f;
    HairParams params;
};
// Reads a preset file's JSON (throws pelt::InputError naming `source` and the bad field).
BrushPreset parse_preset(const QByteArray& json, const QString& source);
QByteArray preset_json(const BrushPreset& preset);

class BrushPanel : public QWidget {
    Q_OBJECT
public:
    explicit BrushPanel(PaintSession* session, QWidget* parent = nullptr);
    // Shows the session's brush (after a document opened, a preset, [ and ]).
    void refresh();
    void applyPreset(const BrushPreset& preset);
    QComboBox* presets() const { return presets_; }

private:
    struct Row {
        QSlider* slider = nullptr;
        QDoubleSpinBox* box = nullptr;
        float HairParams::*field = nullptr;
        double min = 0, max = 1;  // the slider's range (the box's too)
    };
    // A slider and a number box for one row of pelt::hair_parameters().
    void addRow(QGridLayout* grid, const Param<HairParams>& param);
    QDoubleSpinBox* addFraction(QGridLayout* grid, const QString& name, const QString& label, const QString& tip);
    void pickColour(bool tip);
    HairParams shown() const;  // the selected stroke's parameters, or the brush's
    void setShown(const HairParams& params, const QString& what);
    void savePreset();
    void loadPresets();

    PaintSession* session_;
    std::vector<Row> rows_;
    QDoubleSpinBox* radius_ = nullptr;
    QDoubleSpinBox* smoothing_ = nullptr;
    QComboBox* direction_ = nullptr;
    QDoubleSpinBox* mapValue_ = nullptr;
    QPushButton* rootColour_ = nullptr;
    QPushButton* tipColour_ = nullptr;
    QComboBox* presets_ = nullptr;
    QGroupBox* box_ = nullptr;
    std::vector<BrushPreset> presetList_;
    bool quiet_ = false;
};

}  // namespace pelt::app
